"""Teleoperation methods as leader-torque policies plugged into the session loop.

A method decides, every servo tick, the torque rendered on each leader from the
leader's and follower's state. The follower command always comes from the leader
through the coupling (see :mod:`teleguide.teleop.session`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from teleguide.arms import N_JOINTS, SIDES
from teleguide.errors import ConfigError, check_name
from teleguide.robot.coupling import JointCoupling
from teleguide.teleop.gravity import GravityCompensation
from teleguide.teleop.registry import LEADER_LAWS

# (side, leader position, leader velocity, follower tau_ext, leader effort) keys,
# formatted once rather than every servo tick.
_KEYS = tuple(
    (s, f"{s}_joint.pos", f"{s}_joint.vel", f"{s}_joint.tau_ext", f"{s}_joint.effort")
    for s in SIDES
)


class TeleopMethod:
    """Base: no rendered torque at all (a passive leader)."""

    name = "passive"

    def leader_torque(
        self,
        leader: dict[str, np.ndarray],
        follower: dict[str, np.ndarray],
        out: dict[str, np.ndarray],
    ) -> None:
        """Write the torque (Nm) for each leader into ``out[f"{side}_joint.effort"]``."""
        for side in SIDES:
            out[f"{side}_joint.effort"][:] = 0.0

    def adjust_command(self, command: dict[str, np.ndarray]) -> None:
        """Change the follower command in place before it is sent (none by default: the
        command is the operator's, through the leader)."""


class Gello(TeleopMethod):
    """Unilateral joint copy with a gravity-compensated leader (GELLO-style)."""

    name = "gello"

    def __init__(self, gravity: GravityCompensation) -> None:
        if gravity.sides != SIDES:
            raise ConfigError(f"gravity compensation of {gravity.sides}, expected {SIDES}")
        self.gravity = gravity
        self._q = np.zeros((len(SIDES), N_JOINTS))  # both leaders' angles, a row each

    def leader_torque(self, leader, follower, out) -> None:
        """Gravity compensation only."""
        for i, (_, pos, _, _, _) in enumerate(_KEYS):
            self._q[i] = leader[pos]
        tau_g = self.gravity.update_rows(self._q)
        for i, (_, _, _, _, effort) in enumerate(_KEYS):
            out[effort][:] = tau_g[i]


@dataclass(frozen=True)
class ForceFeedbackConfig:
    """FACTR-style force feedback gains."""

    k_ff: float = 0.03  # leader Nm per follower Nm (FACTR's published value)
    deadband: float = 0.5  # follower Nm ignored as sensing noise
    # First-order low-pass on the external torque, Hz: contact make-and-break is an
    # impulse train that a light leader would otherwise rattle on (0 disables it).
    filter_hz: float = 10.0
    # Viscous damping rendered on a leader while its follower is in contact, Nm s/rad.
    # It kept the loop passive when the simulated hand was a stiff, nearly undamped
    # joint spring (30 Nm/rad, 0.3 Nm s/rad): a stiff follower reflected onto a light
    # leader was a limit cycle then. The measured hand brings its own damping, and on its
    # 2-4 Nm/rad wrist 0.15 drags a carried part behind the operator's intent for as
    # long as the grasp is a contact (expert box_open 7/12 with it, 11/12 without, seeds
    # 10000-10011; novice peg and pen e-stops the same either way), so it is off.
    contact_damping: float = 0.0
    servo_dt: float = 0.002  # s, period the filter runs at


class Factr(Gello):
    """Bilateral: contact torques of the follower reflected to the leader, plus gravity
    compensation: ``tau = tau_g(q_l) - k_ff S^T tau_ext``."""

    name = "factr"

    def __init__(
        self,
        gravity: GravityCompensation,
        couplings: dict[str, JointCoupling],
        config: ForceFeedbackConfig = ForceFeedbackConfig(),
    ) -> None:
        super().__init__(gravity)
        self.couplings = couplings
        self.config = config
        hz = config.filter_hz
        # The low-pass's gain per servo tick.
        self.alpha = 1.0 if hz <= 0 else 1.0 - np.exp(-2 * np.pi * hz * config.servo_dt)
        # Both arms as rows of one array: the filter and dead-band are a few NumPy calls.
        self._filtered = np.zeros((len(SIDES), N_JOINTS))
        self.filtered = {side: self._filtered[i] for i, side in enumerate(SIDES)}  # views
        self._raw = np.zeros_like(self._filtered)
        self._clipped = np.zeros_like(self._filtered)
        self._shrunk = np.zeros_like(self._filtered)

    def leader_torque(self, leader, follower, out) -> None:
        """Gravity compensation minus the scaled, filtered, dead-banded external torque."""
        super().leader_torque(leader, follower, out)
        db, raw, clipped, shrunk = self.config.deadband, self._raw, self._clipped, self._shrunk
        for i, (_, _, _, ext, _) in enumerate(_KEYS):
            raw[i] = follower[ext]
        raw -= self._filtered
        raw *= self.alpha
        self._filtered += raw
        # Dead-band as a soft threshold: tau - clip(tau, -db, db).
        np.minimum(self._filtered, db, out=clipped)
        np.maximum(clipped, -db, out=clipped)
        np.subtract(self._filtered, clipped, out=shrunk)
        if not np.count_nonzero(shrunk):  # count_nonzero: a third of any()'s cost
            return
        damping = self.config.contact_damping
        for i, (side, _, vel, _, effort_key) in enumerate(_KEYS):
            if np.count_nonzero(shrunk[i]):
                effort = out[effort_key]
                effort -= self.config.k_ff * self.couplings[side].torque_to_leader(shrunk[i])
                if damping:
                    effort -= damping * leader[vel]


class Guided(TeleopMethod):
    """A base method (``factr`` for Ours-LF, ``gello`` for the no-force-feedback
    ablation) plus value-guided impedance torque on the leaders. The follower command
    still comes from the leader: assistance acts only through the leader's impedance.

    The policy tick (:meth:`policy_tick`) is driven by whoever has the task features
    (the rollout); this servo-side clock counts the servo ticks.
    """

    def __init__(self, base: TeleopMethod, guidance, servo_dt: float, name: str = "ours"):
        self.base, self.guidance, self.servo_dt, self.name = base, guidance, servo_dt, name
        self.ticks = 0
        self._dq: dict[str, np.ndarray] = {}  # leader velocities, refilled every tick

    @property
    def t(self) -> float:
        """Time of the current servo tick."""
        return self.ticks * self.servo_dt

    def policy_tick(self, t: float, observation: np.ndarray, a_tele: np.ndarray):
        """See :meth:`teleguide.assist.guidance.Guidance.policy_tick`."""
        return self.guidance.policy_tick(t, observation, a_tele)

    def servo_torque(self, leader: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The guidance torque per leader (Nm) at this servo tick, from the leaders'
        reading, and the servo clock advanced."""
        for side, _, vel, _, _ in _KEYS:
            self._dq[side] = leader[vel]
        tau = self.guidance.servo_tick(self.t, self._dq)
        self.ticks += 1
        return tau

    def leader_torque(self, leader, follower, out) -> None:
        """The base method's torque plus the guidance torque."""
        self.base.leader_torque(leader, follower, out)
        tau = self.servo_torque(leader)
        for side, _, _, _, effort in _KEYS:
            out[effort] += tau[side]


class Blend(Guided):
    """Direct command blending ``a = (1 - g) a_tele + g a_assist`` (no guidance torque):
    the baseline the paper's impedance rendering is meant to improve on."""

    def leader_torque(self, leader, follower, out) -> None:
        """The base method's torque only; the guidance clock and filter still run."""
        self.base.leader_torque(leader, follower, out)
        self.servo_torque(leader)

    def adjust_command(self, command) -> None:
        """Blend each arm's velocity command toward the actor's (the intensity decays to
        zero on any fault, so an invalid output is never blended in)."""
        g = self.guidance.g_filtered
        out = self.guidance.output
        if g <= 0.0 or not out.valid:
            return
        for side, _, vel, _, _ in _KEYS:
            v = command[vel]
            v *= 1.0 - g
            v += g * out.a_assist[self.guidance.slices[side]]


@dataclass(frozen=True)
class ExplorationConfig:
    """Exploration torque on the leaders while collecting data, in the spirit of DART's
    noise injection (Laskey et al., 2017): a smooth random torque on every leader joint
    that the operator feels and corrects. A human's command is close to a function of the
    state; pushed off their aim, operators show the data how they correct, and the push's
    consequences come from the physics. (Not the learner's ``perturb_std``, which samples
    actions for the conservative term.)"""

    std: float = 0.0  # Nm per joint, stationary standard deviation (0: none)
    # First-order low-pass of white noise, Hz: it sets how long one push lasts (1 s/(2 pi f)).
    cutoff_hz: float = 1.0
    limit: float = 3.0  # the torque is clipped at this many standard deviations
    servo_dt: float = 0.002  # s, period the noise filter runs at

    def __post_init__(self) -> None:
        if self.std < 0 or self.cutoff_hz <= 0 or self.limit <= 0 or self.servo_dt <= 0:
            raise ConfigError(
                f"exploration torque needs std >= 0 and cutoff_hz, limit, servo_dt > 0; got "
                f"std {self.std}, cutoff_hz {self.cutoff_hz}, limit {self.limit}, "
                f"servo_dt {self.servo_dt}"
            )

    def record(self) -> dict[str, float]:
        """The setting as episode metadata (the cut-off reads 0 when there is no torque,
        so that it cannot tell two unexplored collections apart)."""
        return {
            "exploration_std": float(self.std),
            "exploration_hz": float(self.cutoff_hz) if self.std > 0 else 0.0,
        }


class Exploring(TeleopMethod):
    """A base method plus :class:`ExplorationConfig`'s exploration torque. It starts at
    zero, so the leader does not jump; the base method's command adjustment is kept."""

    def __init__(
        self, base: TeleopMethod, config: ExplorationConfig, rng: np.random.Generator
    ) -> None:
        self.base, self.config, self.rng = base, config, rng
        self.name = base.name
        # The low-pass's gain per servo tick.
        self.alpha = 1.0 - np.exp(-2 * np.pi * config.cutoff_hz * config.servo_dt)
        # Innovation scale that makes the filtered noise's stationary std equal ``std``.
        self.gain = config.std * np.sqrt(1.0 - (1.0 - self.alpha) ** 2)
        self.bound = config.limit * config.std  # Nm, where the torque is clipped
        self.torque = np.zeros((len(SIDES), N_JOINTS))
        self._noise = np.zeros_like(self.torque)

    def leader_torque(self, leader, follower, out) -> None:
        """The base method's torque plus the current exploration torque."""
        self.base.leader_torque(leader, follower, out)
        self.rng.standard_normal(out=self._noise)
        self._noise *= self.gain
        self.torque *= 1.0 - self.alpha
        self.torque += self._noise
        # clip(torque, -bound, bound) as two ufuncs: the same values, a third of np.clip's cost
        np.maximum(self.torque, -self.bound, out=self.torque)
        np.minimum(self.torque, self.bound, out=self.torque)
        for i, (_, _, _, _, effort) in enumerate(_KEYS):
            out[effort] += self.torque[i]

    def adjust_command(self, command) -> None:
        """The base method's adjustment."""
        self.base.adjust_command(command)


def make_leader_law(
    name: str,
    gravity: GravityCompensation,
    couplings: dict[str, JointCoupling],
    force_feedback: ForceFeedbackConfig = ForceFeedbackConfig(),
) -> TeleopMethod:
    """The torque law on the leaders called ``name``, one of :data:`LEADER_LAWS`."""
    check_name("leader law", name, LEADER_LAWS)
    builders: dict[str, Callable[[], TeleopMethod]] = {
        "passive": TeleopMethod,
        "gello": lambda: Gello(gravity),
        "factr": lambda: Factr(gravity, couplings, force_feedback),
    }
    return builders[name]()
