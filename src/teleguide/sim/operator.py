"""Simulated human operators: imperfect, but never a coin flip on the outcome.

An operator holds a leader through a finite stiffness,
``tau_h = K_h (q_int - q_l) - D_h dq_l``, so torques rendered on the leader really move
the hand. The intended angles ``q_int`` follow a script of tool waypoints relative to
*perceived* object positions (per-episode bias, per-step noise, reaction delay), timed
by minimum jerk at the operator's speed, solved by damped-least-squares IK on the
follower and mapped through ``S^-1``. A tremor in the 8-12 Hz band rides on top. The
operator sees only what a person would: leader state and delayed, noisy object poses;
nothing here knows which teleoperation method runs.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import mujoco
import numpy as np

from teleguide.arms import N_JOINTS
from teleguide.errors import check_name
from teleguide.robot.coupling import JointCoupling
from teleguide.robot.kinematics import ArmKinematics


@dataclass(frozen=True)
class OperatorParams:
    """One operator. Units: Nm/rad, Nm s/rad, m/s, s, m, rad."""

    skill: str = "expert"
    stiffness: float = 30.0  # K_h, hand-arm stiffness on the leader joints
    damping: float = 0.3  # D_h
    speed: float = 0.15  # tool speed used to time each segment
    reaction_delay: float = 0.15  # perception-to-action delay
    bias_std: float = 0.0015  # per-episode misjudgement of object position, per axis
    depth_bias_std: float = 0.0025  # extra misjudgement along the line of sight (x)
    noise_std: float = 0.001  # per-look perception noise
    tremor: float = 0.0008  # rad, amplitude of the 8-12 Hz physiological tremor
    grasp_timing_std: float = 0.05  # s, error in when the trigger is squeezed
    correction_rate: float = 2.0  # 1/s, how fast a seen error is corrected
    look_period: float = 0.2  # s between visual updates of the target
    # Nm of felt resistance at which the hand stops pressing on: about 1 N at the handle,
    # well above what people can feel there, for an expert.
    yield_threshold: float = 0.2
    haptic_reaction: float = 0.10  # s, touch is felt faster than sight is acted on
    back_off: float = 0.5  # how fast (relative to its pace) it backs off under resistance


SKILLS: dict[str, OperatorParams] = {
    "expert": OperatorParams(),
    "intermediate": OperatorParams(
        skill="intermediate",
        stiffness=30.0,
        yield_threshold=0.3,
        haptic_reaction=0.12,
        speed=0.12,
        reaction_delay=0.25,
        bias_std=0.0035,
        depth_bias_std=0.005,
        noise_std=0.0018,
        tremor=0.0015,
        grasp_timing_std=0.12,
        correction_rate=1.2,
    ),
    "novice": OperatorParams(
        skill="novice",
        stiffness=35.0,
        damping=0.35,
        yield_threshold=0.45,
        haptic_reaction=0.15,
        speed=0.10,
        reaction_delay=0.35,
        bias_std=0.004,
        depth_bias_std=0.0055,
        noise_std=0.0025,
        tremor=0.0025,
        grasp_timing_std=0.25,
        correction_rate=0.6,
    ),
}


def sample_operator(skill: str, seed: int, spread: float = 0.2) -> OperatorParams:
    """An operator of ``skill`` (or ``"mixed"``: a skill drawn by seed), with every
    parameter jittered by up to ``spread`` (relative) around the preset."""
    rng = np.random.default_rng(seed)
    if skill == "mixed":
        skill = str(rng.choice(list(SKILLS)))
    check_name("skill", skill, SKILLS)
    base = SKILLS[skill]
    # Any: mypy checks a ``**`` dict's values against every field, ``skill`` (a str)
    # included, though this one holds only the float fields.
    jitter: dict[str, Any] = {
        name: float(getattr(base, name) * rng.uniform(1 - spread, 1 + spread))
        for name in OperatorParams.__dataclass_fields__
        if name != "skill"
    }
    return replace(base, **jitter)


@dataclass(frozen=True)
class Waypoint:
    """A tool target computed from perceived objects, and the trigger state on arrival.

    ``target`` maps the perceived scene (name -> world position) to a world tool
    position. ``after`` holds the segment until the other hand has completed its
    waypoint of that index (two hands coordinate by watching each other).
    """

    target: Callable[[dict[str, np.ndarray]], np.ndarray]
    grip: float  # trigger closure to hold from arrival on (0 released, 1 squeezed)
    dwell: float = 0.3  # s to stay before moving on
    rot: np.ndarray | None = None  # tool rotation in the arm's base frame; None: default
    after: tuple[str, int] | None = None
    speed_scale: float = 1.0  # < 1 for careful segments (insertions, placing)
    # Re-aim at the target while moving. Off for moves relative to the hand's own
    # position (lift by 10 cm), which would otherwise run away.
    track: bool = True
    # The hand expects to push here (holding a box down, carrying a lid, pulling a cap):
    # resistance stops it pressing on but does not make it back away.
    expect_contact: bool = False


def min_jerk(s: float) -> float:
    """Minimum-jerk time scaling on [0, 1]."""
    s = min(max(s, 0.0), 1.0)
    return s**3 * (10 - 15 * s + 6 * s**2)


class ArmOperator:
    """One hand on one leader (or on a VR controller), following a waypoint script."""

    def __init__(
        self,
        params: OperatorParams,
        script: list[Waypoint],
        coupling: JointCoupling,
        kinematics: ArmKinematics,
        base_pos: np.ndarray,
        tool_rot: np.ndarray,
        rng: np.random.Generator,
        progress: dict[str, int] | None = None,
        side: str = "left",
    ) -> None:
        self.p, self.script, self.S, self.kin = params, script, coupling, kinematics
        self.base_pos = np.asarray(base_pos, dtype=float)
        self.tool_rot = tool_rot
        self.rng = rng
        self.side = side
        self.progress = progress if progress is not None else {}
        self.progress[side] = -1
        self.bias = rng.normal(0, params.bias_std, 3)
        self.bias[0] += rng.normal(0, params.depth_bias_std)  # depth is along x here
        # Tremor: a few sinusoids in 8-12 Hz with random phases, summed per joint.
        self._tremor_f = rng.uniform(8, 12, size=(3, N_JOINTS))
        self._tremor_phase = rng.uniform(0, 2 * np.pi, size=(3, N_JOINTS))
        self._tremor_w = 2 * np.pi * self._tremor_f  # rad/s
        self._tremor_gain = params.tremor / math.sqrt(3)  # three sinusoids, one RMS
        self._grip_shift = rng.normal(0, params.grasp_timing_std, len(script))
        self._seen: deque[tuple[float, dict[str, np.ndarray]]] = deque()
        self.index = -1  # current waypoint; -1 before the first
        self.done = False
        self.grip = 0.0
        self.q_int: np.ndarray | None = None
        self.intent_period = 0.01  # s
        self._seg_goal_q: np.ndarray | None = None
        self._path = np.zeros((1, N_JOINTS))
        self._goal_shift = np.zeros(N_JOINTS)
        self._tau = self._seg_T = 0.0  # progress along the current segment, its duration
        # Unit direction (leader joints) the hand means to travel in now: what it pushes
        # along when something blocks it.
        self.travel = np.zeros(N_JOINTS)
        self._t_last = 0.0
        self._next_look = 0.0

    def observe(self, t: float, objects: dict[str, np.ndarray]) -> None:
        """What the eyes report now (world positions); it reaches the hand
        ``reaction_delay`` later, with this episode's bias and fresh noise."""
        noisy = {
            k: v + self.bias + self.rng.normal(0, self.p.noise_std, 3) for k, v in objects.items()
        }
        self._seen.append((t, noisy))

    def _perceived(self, t: float) -> dict[str, np.ndarray] | None:
        while len(self._seen) > 1 and self._seen[1][0] <= t - self.p.reaction_delay:
            self._seen.popleft()
        if not self._seen or self._seen[0][0] > t - self.p.reaction_delay:
            return None
        return self._seen[0][1]

    def _rot(self, wp: Waypoint) -> np.ndarray:
        return self.tool_rot if wp.rot is None else wp.rot

    def _solve(self, wp: Waypoint, seen: dict[str, np.ndarray], q_seed_l: np.ndarray):
        """Leader angles whose follower tool reaches the waypoint."""
        target = wp.target(seen) - self.base_pos
        q_f = self.kin.ik(target, self._rot(wp), q_init=self.S.to_follower(q_seed_l)).q
        return self.S.to_leader(q_f)

    def _plan(self, wp: Waypoint, seen: dict[str, np.ndarray], start_l: np.ndarray):
        """Knots of a hand path that is straight in the workspace (positions lerped,
        orientations slerped, one IK per knot seeded by the last), and its length.

        People move the hand, not the joints: interpolating joint angles between two
        IK solutions would sweep the arm through whatever lies between.
        """
        q0 = self.S.to_follower(start_l)
        p0, r0 = self.kin.fk(q0)
        p1 = wp.target(seen) - self.base_pos
        distance = float(np.linalg.norm(p1 - p0))
        quat0, quat1 = np.zeros(4), np.zeros(4)
        mujoco.mju_mat2Quat(quat0, r0.ravel())
        mujoco.mju_mat2Quat(quat1, np.asarray(self._rot(wp), dtype=float).ravel())
        turn = np.zeros(3)
        mujoco.mju_subQuat(turn, quat1, quat0)
        angle = float(np.linalg.norm(turn))
        knots = int(np.clip(np.ceil(max(distance / 0.04, angle / 0.3)), 1, 10))
        path, q, quat, mat = [start_l.copy()], q0, np.zeros(4), np.zeros(9)
        for k in range(1, knots + 1):
            s = k / knots
            quat[:] = quat0
            mujoco.mju_quatIntegrate(quat, turn, s)
            mujoco.mju_quat2Mat(mat, quat)
            q = self.kin.ik(p0 + s * (p1 - p0), mat.reshape(3, 3), q_init=q).q
            path.append(self.S.to_leader(q))
        return np.array(path), distance

    def _can_start(self, index: int) -> bool:
        after = self.script[index].after
        return after is None or self.progress.get(after[0], -1) >= after[1]

    def _start_segment(self, t: float, seen: dict[str, np.ndarray]) -> None:
        if self.index >= 0:
            self.progress[self.side] = self.index
        if self.index + 1 >= len(self.script):
            self.done = True  # hold the last intention
            return
        if not self._can_start(self.index + 1):
            return
        self.index += 1
        wp = self.script[self.index]
        if self.q_int is None:
            raise RuntimeError("ArmOperator.start must take hold of the leader before update")
        self._path, distance = self._plan(wp, seen, self.q_int.copy())
        self._goal_shift = np.zeros_like(self.q_int)
        self._seg_goal_q = self._path[-1]
        self._tau = 0.0
        self._seg_T = max(distance / (self.p.speed * wp.speed_scale), 0.3)
        self._next_look = t + self.p.look_period

    def update(self, t: float, felt: float = 0.0) -> np.ndarray:
        """Advance the intention to time ``t`` given the resistance the hand feels (Nm
        beyond moving the leader; 0 without a leader); returns the intended leader
        angles, tremor included.

        Under resistance above ``yield_threshold`` the hand stops pressing on along its
        path, and above twice that it backs off along it, as people do when they feel
        something block them. Resistance is what pushes back along ``travel``.
        """
        dt = t - self._t_last
        self._t_last = t
        seen = self._perceived(t)
        if seen is not None and not self.done:
            if self.index < 0:
                self._start_segment(t, seen)
            else:
                wp = self.script[self.index]
                if self._tau >= self._seg_T + wp.dwell:
                    self._start_segment(t, seen)
                elif wp.track and t >= self._next_look:
                    # Slow visual correction of the goal while moving and holding.
                    goal = self._path[-1] + self._goal_shift
                    fresh = self._solve(wp, seen, goal)
                    blend = 1.0 - np.exp(-self.p.correction_rate * self.p.look_period)
                    self._goal_shift += blend * (fresh - goal)
                    self._next_look = t + self.p.look_period
        if self._seg_goal_q is not None and self.index >= 0:
            thr = self.p.yield_threshold
            if self.script[self.index].expect_contact:
                thr *= 2.0
            pace = min(max(1.0 - (felt - thr) / thr, -self.p.back_off), 1.0)
            if self.script[self.index].expect_contact:
                pace = max(pace, 0.0)
            self._tau = max(self._tau + dt * pace, 0.0)
            s = min_jerk(self._tau / self._seg_T)
            u = s * (len(self._path) - 1)
            k = min(int(u), len(self._path) - 2)  # a plan has a start and at least one knot
            step = self._path[k + 1] - self._path[k]
            knot = self._path[k] + (u - k) * step
            self.q_int = knot + s * self._goal_shift
            tangent = step * (len(self._path) - 1) + self._goal_shift
            norm = float(np.linalg.norm(tangent))
            if norm > 1e-9:
                self.travel = tangent / norm
            if self._tau >= self._seg_T + self._grip_shift[self.index]:
                self.grip = self.script[self.index].grip
        phase = self._tremor_w * t
        phase += self._tremor_phase
        tremor = np.sin(phase, out=phase).sum(0)
        tremor *= self._tremor_gain
        return self.q_int + tremor

    def start(self, q_l: np.ndarray) -> None:
        """Take hold of the leader (or controller) where it is."""
        self.q_int = np.array(q_l, dtype=float)


class Hands:
    """Both hands of one operator: each :class:`ArmOperator` plans its intention at
    ``intent_period`` (100 Hz); the servo-rate part, the intention interpolated in
    between and the hand's spring on the leader, runs on all arms as rows of one array.
    """

    def __init__(self, arms: list[ArmOperator]) -> None:
        if not arms or len({a.intent_period for a in arms}) != 1:
            raise ValueError("hands need at least one arm, all with one intent period")
        self.arms = arms
        self.period = arms[0].intent_period
        n = len(arms)
        self.stiffness = np.array([[a.p.stiffness] for a in arms])
        self.damping = np.array([[a.p.damping] for a in arms])
        self._reaction = np.array([max(a.p.haptic_reaction, 1e-3) for a in arms])
        self._previous, self._target = np.zeros((n, N_JOINTS)), np.zeros((n, N_JOINTS))
        self._torque, self._felt = np.zeros((n, N_JOINTS)), np.zeros(n)
        self._push = np.zeros(n)
        self._travel = np.zeros((n, N_JOINTS))  # each arm's direction of travel, unit rows
        self._travel_peak = np.zeros(n)  # max |travel| per row
        self._t_last = 0.0  # when the arms last planned (they plan together)
        self._planned = False
        self.started = False

    def start(self, q_l: np.ndarray) -> None:
        """Take hold of the leaders (or controllers) where they are, one row per arm."""
        for arm, q in zip(self.arms, q_l, strict=True):
            arm.start(q)
        self._torque[:] = 0.0
        self.started = True

    def intention(self, t: float) -> np.ndarray:
        """The intended leader angles at ``t``, one row per arm: each arm's plan at
        ``intent_period``, interpolated linearly in between (the hand's stiffness acts
        every servo tick on a continuous intention)."""
        if not self.started:
            raise RuntimeError("start() the hands on the leaders first")
        if not self._planned or t - self._t_last >= self.period - 1e-9:
            self._previous[:] = self._target
            for i, arm in enumerate(self.arms):
                self._target[i] = arm.update(t, float(self._felt[i]))
                self._travel[i] = arm.travel
            np.abs(self._travel).max(axis=1, out=self._travel_peak)
            if not self._planned:
                self._previous[:] = self._target
                self._planned = True
            self._t_last = t
        s = min((t - self._t_last) / self.period, 1.0)
        out = self._target - self._previous
        out *= s
        out += self._previous
        return out

    def torque(self, t: float, q_l: np.ndarray, dq_l: np.ndarray) -> np.ndarray:
        """Joint torque of each hand on its leader, ``K_h (q_int - q_l) - D_h dq_l``, one
        row per arm (the array is reused: copy it to keep it)."""
        if not self.started:
            self.start(q_l)
        # What a hand feels as resistance: the part of the torque it last had to apply
        # that pushes along its own direction of travel (moving a gravity-compensated
        # leader freely takes little), in the same per-joint peak as the torque itself,
        # smoothed over its reaction time. A push across its path or a pull along it
        # displaces the hand against its stiffness but does not block it.
        # (Without the plan's 1e-9 tolerance: a tick that rounds short skips this update,
        # as the calibrated operators always have.)
        if t - self._t_last >= self.period or not self._planned:
            np.einsum("ij,ij->i", self._torque, self._travel, out=self._push)
            np.maximum(self._push, 0.0, out=self._push)
            self._push *= self._travel_peak
            alpha = np.minimum(1.0, (t - self._t_last) / self._reaction)
            self._felt += alpha * (self._push - self._felt)
        torque = self.intention(t)
        torque -= q_l
        torque *= self.stiffness
        torque -= self.damping * dq_l
        self._torque[:] = torque
        return self._torque
