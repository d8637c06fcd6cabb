"""The dual-rate teleoperation loop.

Every servo tick (2 ms by default) it reads the leaders and followers, maps leader
to follower command through the coupling ``S``, renders the active method's leader
torques, and advances the world. Every policy tick (40 ms by default) it records a
frame and calls the policy hooks, which is where assistance plugs in. A frame's action
is the mean joint-velocity command over the policy period it starts (the follower
increment over that period divided by its length), so that it is the action taken from
the frame's state and carries no servo-rate tremor aliased to the policy rate. The servo path
reuses preallocated buffers: nothing is allocated or logged there but the few small
temporaries NumPy needs. What happens between frames is kept too: over the servo ticks of
the period that ends at each frame, the peak magnitude and the RMS of each joint's contact
torque and tracking error (``Frame.precursors``; a force spike shorter than a frame
period is in them though no frame reads it).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from teleguide.arms import N_JOINTS, SIDES
from teleguide.errors import ConfigError
from teleguide.robot.coupling import JointCoupling, StackedCoupling
from teleguide.teleop.interfaces import Robot, Teleoperator
from teleguide.teleop.methods import TeleopMethod


@dataclass(frozen=True)
class SessionConfig:
    """Rates and the leader-to-follower command law."""

    servo_dt: float = 0.002  # s, 500 Hz
    policy_dt: float = 0.04  # s, 25 Hz; frames are recorded at this rate
    # Follower velocity command: S dq_l + tracking_gain * (S q_l + q_0 - q_cmd), in 1/s,
    # where q_cmd integrates the commands sent. Correcting the command's own integral, not
    # the measured follower position, keeps a blocked follower from winding up: in
    # contact it presses with its servo stiffness times the leader's overshoot.
    tracking_gain: float = 25.0

    def __post_init__(self) -> None:
        if not (self.servo_dt > 0 and self.tracking_gain >= 0):
            raise ConfigError("SessionConfig.servo_dt must be > 0 and tracking_gain >= 0")
        _ = self.servo_per_policy  # validates the ratio

    @property
    def servo_per_policy(self) -> int:
        """Servo ticks per policy tick."""
        ratio = self.policy_dt / self.servo_dt
        if ratio < 1 or abs(ratio - round(ratio)) > 1e-9:
            raise ConfigError("SessionConfig.policy_dt must be a whole multiple of servo_dt")
        return round(ratio)


@dataclass
class Frame:
    """What one policy tick saw and did (copies, safe to keep).

    ``command`` holds the velocity commands averaged over the period this frame starts
    (complete once the next frame is recorded or the run ends) and the gripper command
    issued at this tick.
    """

    t: float
    leader: dict[str, np.ndarray]
    follower: dict[str, np.ndarray]
    command: dict[str, np.ndarray]
    leader_torque: dict[str, np.ndarray]
    # Over the servo ticks since the previous frame, this one's included: per side, the
    # peak |.| and the RMS of the contact torque (``<side>_joint.tau_ext_peak``, ``_rms``,
    # Nm) and of the tracking error, follower less leader through S (``<side>_joint.
    # tracking_error_peak``, ``_rms``, rad). Empty for a robot without contact torques.
    precursors: dict[str, np.ndarray] = field(default_factory=dict)


def _copy(d: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {k: np.array(v, copy=True) for k, v in d.items()}


def record_frame(
    t: float,
    leader: Mapping[str, np.ndarray],
    follower: Mapping[str, np.ndarray],
    command: Mapping[str, np.ndarray],
    leader_torque: Mapping[str, np.ndarray],
    precursors: dict[str, np.ndarray],
) -> Frame:
    """The frame of a policy tick, its readings and commands copied (the loop reuses
    its buffers)."""
    return Frame(
        t=t,
        leader=_copy(leader),
        follower=_copy(follower),
        command=_copy(command),
        leader_torque=_copy(leader_torque),
        precursors=precursors,
    )


# (side, position key, velocity key, gripper key), formatted once, not every tick.
_KEYS = tuple((s, f"{s}_joint.pos", f"{s}_joint.vel", f"{s}_gripper.pos") for s in SIDES)
_TORQUE_KEYS = tuple(f"{s}_joint.tau_ext" for s in SIDES)
# Frame.precursors keys: rows of the servo window (contact torques, then tracking errors).
_PRECURSOR_ROWS = tuple(
    f"{s}_joint.{quantity}" for quantity in ("tau_ext", "tracking_error") for s in SIDES
)


def records_precursors(robot: Robot) -> bool:
    """Whether a session on ``robot`` keeps the servo-rate precursors (``Frame.precursors``):
    only a robot that reads its joints' contact torques."""
    return set(_TORQUE_KEYS) <= set(robot.observation_features)


def close_window(peak: np.ndarray, squares: np.ndarray, ticks: int) -> dict[str, np.ndarray]:
    """``Frame.precursors`` from a servo window's running peak |.| and sum of squares
    (rows as ``_PRECURSOR_ROWS``) over ``ticks`` ticks; both are zeroed for the next."""
    rms = np.sqrt(squares / ticks)
    out = {}
    for i, key in enumerate(_PRECURSOR_ROWS):
        out[f"{key}_peak"] = peak[i].copy()
        out[f"{key}_rms"] = rms[i]
    peak[:] = 0.0
    squares[:] = 0.0
    return out


ServoHook = Callable[[float, Mapping[str, np.ndarray], Mapping[str, np.ndarray]], None]
PolicyHook = Callable[[Frame], bool | None]


@dataclass
class Session:
    """Runs a method on a robot/teleoperator pair; ``advance`` moves time one servo tick
    (the simulator's step, or a rate keeper on hardware)."""

    robot: Robot
    teleop: Teleoperator
    method: TeleopMethod
    couplings: Mapping[str, JointCoupling]
    advance: Callable[[], None]
    config: SessionConfig = SessionConfig()
    servo_hooks: list[ServoHook] = field(default_factory=list)  # e.g. the simulated hand
    policy_hooks: list[PolicyHook] = field(default_factory=list)
    frames: list[Frame] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._command = {k: np.zeros(s) for k, s in self.robot.action_features.items()}
        # Both arms as rows of one array on the servo path; the command's per-side
        # velocity entries are views of its rows.
        n = len(_KEYS)
        self._stacked = StackedCoupling([self.couplings[s] for s, _, _, _ in _KEYS])
        self._leader_pos, self._leader_vel = np.zeros((n, N_JOINTS)), np.zeros((n, N_JOINTS))
        self._q_des, self._velocity, self._sent = (np.zeros((n, N_JOINTS)) for _ in range(3))
        for i, (_, _, vel, _) in enumerate(_KEYS):
            self._command[vel] = self._velocity[i]
        self._q_cmd: np.ndarray | None = None
        self._torque = {k: np.zeros(s) for k, s in self.teleop.feedback_features.items()}
        self.t = 0.0
        self.ticks = 0
        self._servo_per_policy = self.config.servo_per_policy
        # Running sum of the velocity commands over the open policy period.
        self._period_sum = np.zeros((n, N_JOINTS))
        self._period_ticks = 0
        # The servo window of the precursors: each tick's contact torques and tracking
        # errors (rows as _PRECURSOR_ROWS), their running peak |.| and sum of squares.
        self._windowed = records_precursors(self.robot)
        self._reading = np.zeros((2 * n, N_JOINTS))
        self._scratch = np.zeros_like(self._reading)
        self._peak, self._squares = np.zeros_like(self._reading), np.zeros_like(self._reading)
        self._window_ticks = 0

    def follower_command(
        self, leader: Mapping[str, np.ndarray], follower: Mapping[str, np.ndarray]
    ) -> dict[str, np.ndarray]:
        """Joint-velocity command that makes each follower track its leader through S."""
        q_l, dq_l = self._leader_pos, self._leader_vel
        for i, (_, pos, vel, grip) in enumerate(_KEYS):
            q_l[i] = leader[pos]
            dq_l[i] = leader[vel]
            self._command[grip][:] = leader[grip]
        if self._q_cmd is None:  # first tick: start from where the follower is
            self._q_cmd = np.stack([np.asarray(follower[pos], float) for _, pos, _, _ in _KEYS])
        q_des = self._stacked.to_follower(q_l, out=self._q_des)
        v = self._velocity
        np.subtract(q_des, self._q_cmd, out=v)
        v *= self.config.tracking_gain
        v += self._stacked.gain * dq_l
        return self._command

    def tick(self) -> Frame | None:
        """One servo tick; returns the frame when this tick was also a policy tick."""
        leader = self.teleop.get_action()
        follower = self.robot.get_observation()
        for hook in self.servo_hooks:
            hook(self.t, leader, follower)
        command = self.follower_command(leader, follower)
        self.method.leader_torque(leader, follower, self._torque)
        if self._windowed:
            self._watch(follower)
        frame = None
        if self.ticks % self._servo_per_policy == 0:
            self._close_period()
            precursors = self._close_window() if self._windowed else {}
            frame = record_frame(self.t, leader, follower, command, self._torque, precursors)
            self.frames.append(frame)
        self._period_sum += self._velocity
        self._period_ticks += 1
        self.method.adjust_command(command)  # after recording: frames keep the operator's
        sent = self.robot.send_action(command)
        for i, (_, _, vel, _) in enumerate(_KEYS):
            self._sent[i] = sent[vel]
        self._sent *= self.config.servo_dt
        if self._q_cmd is None:  # follower_command above sets it on the first tick
            raise RuntimeError("tick: follower_command left no commanded position")
        self._q_cmd += self._sent
        self.teleop.send_feedback(self._torque)
        self.advance()
        self.ticks += 1
        self.t = self.ticks * self.config.servo_dt
        return frame

    def run(self, duration: float) -> list[Frame]:
        """Run for ``duration`` seconds or until a policy hook returns True."""
        n = round(duration / self.config.servo_dt)
        for _ in range(n):
            frame = self.tick()
            if frame is not None and any(hook(frame) for hook in self.policy_hooks):
                break
        self._close_period()
        return self.frames

    def _watch(self, follower: Mapping[str, np.ndarray]) -> None:
        """Add this tick's contact torques and tracking errors to the servo window."""
        r, n = self._reading, len(_KEYS)
        for i, (_, pos, _, _) in enumerate(_KEYS):
            r[i] = follower[_TORQUE_KEYS[i]]
            r[n + i] = follower[pos]
        r[n:] -= self._q_des  # the follower less where its leader asks it to be
        np.abs(r, out=self._scratch)
        np.maximum(self._peak, self._scratch, out=self._peak)
        np.multiply(r, r, out=self._scratch)
        self._squares += self._scratch
        self._window_ticks += 1

    def _close_window(self) -> dict[str, np.ndarray]:
        """The window's precursors (``Frame.precursors``), and a new window."""
        out = close_window(self._peak, self._squares, self._window_ticks)
        self._window_ticks = 0
        return out

    def _close_period(self) -> None:
        """Store the mean velocity command of the period the last frame opened."""
        if self.frames and self._period_ticks:
            command = self.frames[-1].command
            for i, (_, _, vel, _) in enumerate(_KEYS):
                np.divide(self._period_sum[i], self._period_ticks, out=command[vel])
        self._period_sum[:] = 0.0
        self._period_ticks = 0
