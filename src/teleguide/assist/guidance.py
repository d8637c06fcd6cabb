"""Value-guided impedance assistance (Algorithm 2), for both arms. NumPy only.

Policy tick (every ``dt_pi``): ``a_assist = pi(s)`` from the configured direction
(``GuidanceConfig.direction``: the actor, the chunk critic's choice among the behaviour
prior's draws and the operator's command, the prior's mean, or the operator's command plus
a step up the learned value's gradient along each tool, ``value_gradient``, which the
model is given by ``teleguide.sim.rollout.with_direction``), ``Q~ = norm(Q(s,
a_tele))``; per arm the follower increment ``a_assist * dt_pi`` maps to the leader through
``S^-1``, saturated per joint at ``dq_max``: ``dq_des = sat(S^-1 a_assist dt_pi) / dt_pi``.
The intensity ``g`` comes from the configured risk (``GuidanceConfig.risk``):

- ``q``, the paper's: ``g = clip(2 sigmoid(kappa (tau_g - Q~)) - 1, 0, 1)``. As printed,
  the paper's ``clip(sigmoid(.), 0, 1)`` never clips and gives ``g = 1/2`` at ``Q~ =
  tau_g``; the odd-symmetric form used here is exactly zero for ``Q~ >= tau_g``
  (transparent when safe: with ``K_min = 0`` only the damping remains) and rises as
  steeply below it;
- ``warning``: the failure warning fitted with the model (``risk.json``: ``1 - Q~``, the
  failure head's ``p^(H)`` or their calibrated combination), low-passed over policy ticks
  as the warning is, against its alarm threshold (set on calibration successes for a
  false-alarm target): ``g = clip(2 sigmoid(kappa_warning (logit r - logit r_alarm)) - 1,
  0, 1)``, zero below the alarm;
- ``max``: the larger of the two;
- ``none``: ``g = 1`` throughout, for a direction that says itself where it asks for
  something (``value_gradient`` on the goal value asks nothing outside the region it was
  fitted on, nor where its slope is flat).

Servo tick (every ``dt_s``): ``g`` is low-passed; ``K_v = K_min + g (K_max - K_min)``;
the torque on each leader follows the configured law (``GuidanceConfig.law``), saturated
at ``tau_max`` and rate-limited:

- ``attractor``, the paper's: ``K_v (dq_des - dq_l) - D_0 dq_l``. It pulls the leader
  toward the actor's velocity, and so also resists every change of speed the operator
  makes, toward the goal or not;
- ``correction``: ``K_v c - D_0 dq_l`` with ``c = sat(S^-1 (a_assist - a_tele) dt_pi) /
  dt_pi``, only the difference between the actor's command and the operator's: it pushes
  where the actor would go differently and leaves the operator's own speed alone;
- ``anisotropic``: ``-K_v min(u . dq_l, 0) u - D_0 dq_l`` with ``u`` the unit direction of
  ``c`` per arm: resistance to the part of the leader's motion that runs against the
  correction, none along it or across it (the paper's "motions aligned with
  failure-prone directions increasingly resistive, while preserving compliance along safer
  directions").

Whatever goes wrong (non-finite state or model output, a policy output older than the
watchdog, no model), the guidance's target intensity and reference go to zero and the
filter and the rate limit take the torque there smoothly; the torque never exceeds
``tau_max`` nor changes faster than ``tau_rate``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal, get_args

import numpy as np

from teleguide import _fast
from teleguide.arms import N_JOINTS, SIDES
from teleguide.assist.model import AssistModel
from teleguide.errors import ConfigError, check_name

# How the guidance acts on a leader, and what sets its intensity (module docstring);
# the paper's first.
Law = Literal["attractor", "correction", "anisotropic"]
LAWS: tuple[Law, ...] = get_args(Law)
RiskSource = Literal["q", "warning", "max", "none"]
RISK_SOURCES: tuple[RiskSource, ...] = get_args(RiskSource)
Direction = Literal["actor", "chunk", "prior", "value_gradient", "model", "intervention"]
DIRECTIONS: tuple[Direction, ...] = get_args(Direction)
GradientValue = Literal["q", "aux", "goal"]
TakeoverReference = Literal["operators", "command", "none"]
TAKEOVER_REFERENCES: tuple[TakeoverReference, ...] = get_args(TakeoverReference)
GRADIENT_VALUES: tuple[GradientValue, ...] = get_args(GradientValue)
# What holds a part back: the goal value's upward slope, or the near-term value's gain
# from a move across.
HoldBackValue = Literal["goal", "near"]
HOLD_BACK_VALUES: tuple[HoldBackValue, ...] = get_args(HoldBackValue)


@dataclass(frozen=True)
class GuidanceConfig:
    """Algorithm 2's parameters, with the paper's names (leader joints are small servos)."""

    K_min: float = 0.0  # Nm s/rad, stiffness of the velocity attractor when safe
    # Nm s/rad, at full intensity: 15 with the anisotropic law, chosen with the law and the
    # direction below (docs/results/directions.md). The paper's row (ours_paper) keeps the
    # 1 it was built with; the station's pose-free choice (teleguide.hw.assist) the 0.5 of
    # the attractor.
    K_max: float = 15.0
    D_0: float = 0.02  # Nm s/rad, constant damping
    tau_max: float = 0.8  # Nm per joint
    tau_rate: float = 15.0  # Nm/s per joint
    g_cutoff_hz: float = 5.0  # low-pass of g at the servo rate
    kappa: float = 15.0  # sigmoid slope
    tau_g: float | None = None  # sigmoid centre on Q~; None: the model's calibrated tau
    dq_max: float = 0.05  # rad per policy period, leader side
    watchdog_periods: float = 3.0  # policy periods before an output counts as stale
    dt_pi: float = 0.04  # s
    dt_s: float = 0.002  # s
    fixed_g: float | None = None  # constant intensity (the ours_const_g ablation)
    # The torque law on the leaders (module docstring) and where a_assist comes from:
    # "actor", the paper's (the model's actor, trained with LearnConfig.actor_objective),
    # "chunk", the chunk critic's choice among the behaviour prior's draws and the
    # operator's own command (a model trained with LearnConfig.chunk_frames > 0;
    # learn/chunk.py), "prior", that prior's mean unranked, or "value_gradient", a step
    # up the learned value's slope along each tool (teleguide.learn.value_gradient).
    # Chosen on validation operators (seeds 70000-70079, 80 pairs per task,
    # docs/results/directions.md): the anisotropic law at K_max 15 toward the goal value's
    # slope, across only, at g = 1 wherever the goal value covers the state (risk "none").
    # Against factr it rescued 30 trials and lost 19 over the four tasks (peg 7 / 6, cup
    # 14 / 4, pen 6 / 5, box 3 / 4), chosen among five settings on peg and cup; held out
    # (seeds 1000000-1000079) 30 rescued and 22 lost, p 0.17, not the bar. Intensity
    # from Q~ or the warning was level with factr (15 / 17, 11 / 9); the attractor toward
    # the prior's mean at K_max 0.5, the choice before, needs no object poses and stays the
    # station's (teleguide.hw.assist.STATION_GUIDANCE). ours_paper keeps the attractor, the
    # actor and Q~.
    law: Law = "anisotropic"
    # With the anisotropic law: the leader correction's size (rad/s, per arm) at which it
    # resists at full K_v; a smaller one resists in proportion (a weak, uncertain slope
    # asks less firmly). 0: full wherever there is a correction (the direction alone).
    # 0.08: about the size of the goal value's correction at its cap (its median on cup's
    # validation frames, 0.07-0.08). On the validation pairs (seeds 70000-70079, models of
    # the watched collections) full resistance everywhere cost pen +2.1 s a trial, where
    # the goal value's slope is weak and asks on 80% of the frames; at 0.08 pen's paired
    # time is +0.5 s, pooled +0.25 s against +0.77 s, with 32 rescued and 16 lost against
    # 32 and 14 (docs/results/interventions.md).
    anisotropic_full: float = 0.08
    risk: RiskSource = "none"  # what sets the intensity g (module docstring)
    direction: Direction = "value_gradient"
    # Slope of g per unit of logit of the warning above its alarm: g reaches 0.46 at odds
    # e times the alarm's, 0.76 at e^2 (with "warning" or "max").
    kappa_warning: float = 1.0
    # The "value_gradient" direction (teleguide.learn.value_gradient): the learned value's
    # gradient along a consistent displacement of each tool, by central differences of
    # gradient_step (m); the correction moves the tool at up to gradient_cap (m/s),
    # reached where the value changes by gradient_saturation per metre; the value is the
    # critic's Q~ at the operator's command ("q"), the failure head's 1 - p^(H) ("aux"), or
    # the goal value, the success probability of the goal-frame positions alone ("goal";
    # teleguide.learn.goal_value, trained with LearnConfig.goal_value_steps > 0).
    gradient_step: float = 0.005
    gradient_cap: float = 0.03
    gradient_saturation: float = 10.0
    gradient_value: GradientValue = "goal"
    # False: the correction moves the tools across only (the gradient's vertical part
    # dropped), as the lateral oracle of the ceiling does.
    gradient_vertical: bool = False
    # With gradient_vertical False: keep the vertical part where it points up, where the
    # value falls as the held part goes down (a misaligned peg over the rim), as the
    # oracle holds a misaligned part back; going down stays the operator's.
    gradient_hold_back: bool = False
    # The vertical part, where it holds back, times this: the goal value's slope is mostly
    # across (the offset decides), so its upward part alone resists a push down weakly.
    gradient_hold_back_gain: float = 1.0
    # What holds back: "goal", the goal value's upward slope (above); or "near", the
    # near-term goal value (no failure within its horizon; LearnConfig.near_value_steps),
    # beside the goal value's slope across, as the oracle holds back beside its steering:
    # where a move across of hold_back_radius (m) would raise it by more than
    # hold_back_threshold (probability), the hand holding the part rises (the one holding
    # its goal sinks) at gradient_cap * min(1, excess / hold_back_saturation), shared. Set
    # on peg's and cup's near-term values before any closed-loop trial: the gain is at most
    # 0.035 with the part on its goal's axis and 0.1-0.5 with it 6-14 mm off (peg) or
    # beyond its 12 mm tolerance (cup) within 2 cm of the goal (its upward slope instead
    # points down on the rim, where extrapolation decides; docs/results/directions.md).
    hold_back_value: HoldBackValue = "goal"
    # With "near": how long (s, time constant) a hold-back outlasts the frames that ask
    # for it, as a peak that decays over policy ticks of dt_pi. The operator stops pressing
    # and looks again only when held back steadily (its hand's give-up time), and the
    # near-term value asks on some frames of a rim landing and not on others. 0: none (on
    # validation operators 1 s jammed more pegs: it also holds on over aligned ones).
    hold_back_memory_s: float = 0.0
    hold_back_radius: float = 0.005
    hold_back_threshold: float = 0.04
    hold_back_saturation: float = 0.12
    # The "model" direction (teleguide.learn.lookahead): candidate tool motions of
    # gradient_step (m) over the chunk around the operator's, scored by the goal value where the
    # look-ahead model says they lead (trained with LearnConfig.dynamics_steps > 0), less
    # lookahead_pessimism per metre of its members' spread, and averaged with weights
    # exp(score / lookahead_temperature) (success probability).
    lookahead_temperature: float = 0.01
    lookahead_pessimism: float = 10.0
    # The "intervention" direction (teleguide.learn.takeover): toward the command of the
    # expert who took the leaders over in an intervention collection (the takeover model,
    # LearnConfig.takeover_steps), each tool's offset capped at gradient_cap; False keeps
    # its part across only. From what: "none", the expert's command alone, a field like
    # the value's slope; "operators", the operators' fitted mean command at the state
    # (what the expert does differently there); or "command", the operator's own command
    # of the moment. Chosen on the agreement with the oracle of fresh validation frames,
    # across, with the takeover frames' fit alone: from none +0.40 on peg and +0.60 on
    # cup; from the operators' mean -0.30 and +0.19 (it compares the expert's fine
    # corrections with the operators' transit); from the command of the moment -0.02 and
    # +0.02 (one frame's tremor and pace); docs/results/interventions.md.
    takeover_vertical: bool = False
    takeover_reference: TakeoverReference = "none"

    def __post_init__(self) -> None:
        check_name("guidance law", self.law, LAWS)
        check_name("guidance risk", self.risk, RISK_SOURCES)
        check_name("guidance direction", self.direction, DIRECTIONS)
        check_name("gradient value", self.gradient_value, GRADIENT_VALUES)
        check_name("hold-back value", self.hold_back_value, HOLD_BACK_VALUES)
        check_name("takeover reference", self.takeover_reference, TAKEOVER_REFERENCES)
        if not (math.isfinite(self.hold_back_memory_s) and self.hold_back_memory_s >= 0):
            raise ConfigError(
                f"GuidanceConfig.hold_back_memory_s must be >= 0 s; got {self.hold_back_memory_s}"
            )
        hold = (self.hold_back_radius, self.hold_back_threshold, self.hold_back_saturation)
        if not (all(math.isfinite(x) for x in hold) and min(hold) >= 0 and hold[0] * hold[2] > 0):
            raise ConfigError(
                "GuidanceConfig.hold_back_radius and hold_back_saturation must be > 0 and "
                f"hold_back_threshold >= 0; got {hold}"
            )
        gradient = (
            self.gradient_step,
            self.gradient_cap,
            self.gradient_saturation,
            self.gradient_hold_back_gain,
        )
        if not all(math.isfinite(x) and x > 0 for x in gradient):
            raise ConfigError(
                "GuidanceConfig.gradient_step, gradient_cap, gradient_saturation and "
                "gradient_hold_back_gain must be > 0; "
                f"got {gradient}"
            )
        if not (math.isfinite(self.lookahead_temperature) and self.lookahead_temperature > 0):
            raise ConfigError(
                "GuidanceConfig.lookahead_temperature must be > 0; got "
                f"{self.lookahead_temperature}"
            )
        if not (math.isfinite(self.lookahead_pessimism) and self.lookahead_pessimism >= 0):
            raise ConfigError(
                f"GuidanceConfig.lookahead_pessimism must be >= 0; got {self.lookahead_pessimism}"
            )
        if not (math.isfinite(self.kappa_warning) and self.kappa_warning > 0):
            raise ConfigError(f"GuidanceConfig.kappa_warning must be > 0; got {self.kappa_warning}")
        if not 0 <= self.K_min <= self.K_max or self.D_0 < 0:
            raise ConfigError(
                f"GuidanceConfig needs 0 <= K_min <= K_max and D_0 >= 0; got K_min {self.K_min}, "
                f"K_max {self.K_max}, D_0 {self.D_0}"
            )
        if not (self.tau_max > 0 and self.tau_rate > 0 and self.dq_max > 0):
            raise ConfigError(
                f"GuidanceConfig.tau_max, tau_rate and dq_max must be > 0; got {self.tau_max}, "
                f"{self.tau_rate}, {self.dq_max}"
            )
        if not (self.dt_pi > 0 and self.dt_s > 0 and self.watchdog_periods > 0):
            raise ConfigError("GuidanceConfig.dt_pi, dt_s and watchdog_periods must be > 0")
        if not (math.isfinite(self.anisotropic_full) and self.anisotropic_full >= 0):
            raise ConfigError(
                "GuidanceConfig.anisotropic_full must be finite and >= 0 rad/s; "
                f"got {self.anisotropic_full}"
            )
        if self.fixed_g is not None and not 0 <= self.fixed_g <= 1:
            raise ConfigError(f"GuidanceConfig.fixed_g must be in [0, 1]; got {self.fixed_g}")


@dataclass
class PolicyOutput:
    """What the last policy tick decided (logged per frame)."""

    t: float = -math.inf
    valid: bool = False  # False: no model, or a non-finite input or output
    q_norm: float = float("nan")
    risk: float = float("nan")  # the smoothed warning (NaN when g comes from Q~ alone)
    g: float = 0.0
    a_assist: np.ndarray = field(default_factory=lambda: np.zeros(2 * (N_JOINTS + 1)))
    dq_des: dict[str, np.ndarray] = field(
        default_factory=lambda: {s: np.zeros(N_JOINTS) for s in SIDES}
    )


def intensity(q_norm: float, tau_g: float, kappa: float) -> float:
    """``g = clip(2 sigmoid(kappa (tau_g - Q~)) - 1, 0, 1)``: 0 at and above ``tau_g``."""
    z = max(min(kappa * (tau_g - q_norm), 50.0), -50.0)
    return min(max(2.0 / (1.0 + math.exp(-z)) - 1.0, 0.0), 1.0)


def _logit(p: float) -> float:
    p = min(max(p, 1e-6), 1.0 - 1e-6)
    return math.log(p / (1.0 - p))


def warning_intensity(risk: float, alarm: float, kappa: float) -> float:
    """``g = clip(2 sigmoid(kappa (logit risk - logit alarm)) - 1, 0, 1)``: 0 at and below
    the alarm threshold, rising with the odds of failure above it."""
    return intensity(-_logit(risk), -_logit(alarm), kappa)


class Guidance:
    """Both arms' guidance from one model (an :class:`AssistModel`, as
    :class:`teleguide.learn.export.NumpyModel` is; None gives no guidance).

    ``action_slices[side]`` picks that arm's joint-velocity entries of the action, and
    ``leader_gains[side]`` is the diagonal of that arm's coupling ``S``.
    """

    def __init__(
        self,
        model: AssistModel | None,
        config: GuidanceConfig,
        action_slices: Mapping[str, slice],
        leader_gains: Mapping[str, np.ndarray],
    ) -> None:
        self.model, self.config = model, config
        self.slices = dict(action_slices)
        # Both arms' joint-velocity entries of the action, and S^-1 dt_pi for them.
        self._joints = np.concatenate(
            [np.arange(self.slices[s].start, self.slices[s].stop) for s in SIDES]
        )
        gains = np.concatenate([np.asarray(leader_gains[s], dtype=float) for s in SIDES])
        self._step_gain = config.dt_pi / gains
        cal = None if model is None else model.calibration
        self.tau_g = (
            config.tau_g if config.tau_g is not None else (cal.tau if cal is not None else 0.5)
        )
        if model is not None and config.direction not in model.directions:
            raise ConfigError(
                f"guidance direction {config.direction!r}: the model has "
                f"{', '.join(model.directions)} (chunk and prior: train with --chunk-frames, "
                "which resumes a finished checkpoint; value_gradient, model and intervention: "
                "a session with object poses adds them; or set --guidance.direction actor)"
            )
        reads_warning = config.risk in ("warning", "max")
        self.warning = model.warning if model is not None and reads_warning else None
        if model is not None and reads_warning:
            if self.warning is None:
                raise ConfigError(
                    f"guidance risk {config.risk!r} needs the model's fitted warning "
                    "(risk.json, written by teleguide train); this model has none"
                )
            if self.warning.failure != "head":
                raise ConfigError(
                    f"guidance risk {config.risk!r}: the live model has the failure head "
                    f"only, but its warning reads p^(H) of the {self.warning.failure!r}"
                )
        self._risk_level: float | None = None  # the low-passed warning, from the first tick
        smoothing = 0.0 if self.warning is None else self.warning.smoothing_s
        self._risk_alpha = 1.0 if smoothing <= 0 else 1.0 - math.exp(-config.dt_pi / smoothing)
        self.output = PolicyOutput()
        self.g_filtered = 0.0
        # Both arms as rows of one array: a servo tick is a handful of NumPy calls.
        self._torque = np.zeros((len(SIDES), N_JOINTS))
        self.tau = {s: self._torque[i] for i, s in enumerate(SIDES)}  # row views
        self._dq, self._want = np.zeros_like(self._torque), np.zeros_like(self._torque)
        self._dq_des = np.zeros_like(self._torque)
        self._correction = np.zeros_like(self._torque)  # leader rad/s, per arm
        self._unit = np.zeros_like(self._torque)  # the correction's direction, unit rows
        self._scratch = np.zeros_like(self._torque)
        self._along = np.zeros((len(SIDES), 1))  # the leader's speed along the correction
        self._along_flat = self._along[:, 0]  # the same, as a vector (einsum writes it)
        self._law = {
            "attractor": self._attractor,
            "correction": self._correction_law,
            "anisotropic": self._anisotropic,
        }[config.law]
        self._alpha = 1.0 - math.exp(-2 * math.pi * config.g_cutoff_hz * config.dt_s)
        self._step = config.tau_rate * config.dt_s
        self.faults = 0  # policy ticks that fell back to zero guidance

    def policy_tick(self, t: float, observation: np.ndarray, a_tele: np.ndarray) -> PolicyOutput:
        """Score the operator's command and take the actor's direction (both arms)."""
        c = self.config
        out = PolicyOutput(t=t)
        s = np.asarray(observation, dtype=np.float64)
        a = np.asarray(a_tele, dtype=np.float64)
        if self.model is None or not (np.isfinite(s).all() and np.isfinite(a).all()):
            self.faults += 1
            self.output = out  # g = 0, dq_des = 0
            return out
        # The model clips its inputs to the training range; one fused pass.
        q, p, a_assist = self.model.evaluate(
            s[None], a[None], failure=self.warning is not None, direction=c.direction
        )
        a_assist = np.asarray(a_assist, dtype=float)[0]
        calibration = self.model.calibration
        q_raw = float(q[0])  # checked raw: normalising would clip an infinite score to 1
        q_norm = q_raw if calibration is None else float(calibration.normalise(q_raw))
        risk = 0.0
        if self.warning is not None:
            risk = float(self.warning.raw(q_norm, float(p[0]) if p is not None else math.nan))
        finite = math.isfinite(q_raw) and math.isfinite(q_norm) and math.isfinite(risk)
        if not (finite and np.isfinite(a_assist).all()):
            self.faults += 1
            self.output = out
            return out
        out.valid, out.q_norm, out.a_assist = True, q_norm, a_assist
        out.g = c.fixed_g if c.fixed_g is not None else self._intensity(q_norm, risk, out)
        step = self._leader_reference(a_assist[self._joints])
        self._dq_des[:] = step.reshape(self._dq_des.shape)
        if c.law != "attractor":  # what the actor would do differently, on the leader
            self._correction[:] = self._leader_reference(
                a_assist[self._joints] - a[self._joints]
            ).reshape(self._correction.shape)
            norm = np.sqrt(np.einsum("ij,ij->i", self._correction, self._correction))
            self._unit[:] = 0.0  # an arm with no correction resists nothing
            np.divide(self._correction, norm[:, None], out=self._unit, where=norm[:, None] > 0)
            if c.anisotropic_full > 0:  # sqrt: the law multiplies by the unit row twice
                self._unit *= np.sqrt(np.minimum(norm / c.anisotropic_full, 1.0))[:, None]
        n = N_JOINTS
        out.dq_des = {side: step[n * i : n * i + n] for i, side in enumerate(SIDES)}
        self.output = out
        return out

    def _intensity(self, q_norm: float, risk: float, out: PolicyOutput) -> float:
        """``g`` from the configured risk; the warning is low-passed over policy ticks
        (from its first value, as the offline warning is)."""
        c = self.config
        if c.risk == "none":
            return 1.0
        g_q = intensity(q_norm, self.tau_g, c.kappa)
        if self.warning is None:
            return g_q
        level = risk if self._risk_level is None else self._risk_level
        level += self._risk_alpha * (risk - level)
        self._risk_level = out.risk = level
        g_w = warning_intensity(level, self.warning.threshold, c.kappa_warning)
        return g_w if c.risk == "warning" else max(g_q, g_w)

    def _leader_reference(self, follower_velocity: np.ndarray) -> np.ndarray:
        """``sat(S^-1 v dt_pi, dq_max) / dt_pi``: a follower joint velocity (both arms) as
        the leader velocity of one policy period's increment, bounded per joint."""
        c = self.config
        step = follower_velocity * self._step_gain
        np.minimum(step, c.dq_max, out=step)
        np.maximum(step, -c.dq_max, out=step)
        step /= c.dt_pi
        return step

    def _attractor(self, k_v: float, dq: np.ndarray, want: np.ndarray) -> None:
        # K_v (dq_des - dq_l) - D_0 dq_l, as K_v dq_des - (K_v + D_0) dq_l
        np.multiply(dq, -(k_v + self.config.D_0), out=want)
        want += k_v * self._dq_des

    def _correction_law(self, k_v: float, dq: np.ndarray, want: np.ndarray) -> None:
        np.multiply(dq, -self.config.D_0, out=want)
        want += k_v * self._correction

    def _anisotropic(self, k_v: float, dq: np.ndarray, want: np.ndarray) -> None:
        np.multiply(dq, -self.config.D_0, out=want)
        # u . dq_l per arm (einsum, not vecdot: its sums are the ones the law was chosen with)
        along = _fast.einsum("ij,ij->i", dq, self._unit, out=self._along_flat)
        if along[0] < 0.0 or along[1] < 0.0:  # an arm moves against its correction
            np.minimum(self._along, 0.0, out=self._along)  # resist that part
            self._along *= k_v
            np.multiply(self._along, self._unit, out=self._scratch)
            want -= self._scratch

    def servo_tick(self, t: float, dq_leader: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Guidance torque per leader (Nm), bounded in size and rate."""
        c, out = self.config, self.output
        active = out.valid and t - out.t <= c.watchdog_periods * c.dt_pi
        self.g_filtered += self._alpha * ((out.g if active else 0.0) - self.g_filtered)
        k_v = c.K_min + self.g_filtered * (c.K_max - c.K_min)
        dq, want = self._dq, self._want
        dq[0], dq[1] = dq_leader[SIDES[0]], dq_leader[SIDES[1]]
        if active and math.isfinite(float(np.vdot(dq, dq))):
            self._law(k_v, dq, want)
            _fast.clip(want, -c.tau_max, c.tau_max, out=want)
        else:
            want.fill(0.0)  # stale, faulty or no reading: the guidance decays to nothing
        want -= self._torque  # the change asked for, rate-limited
        _fast.clip(want, -self._step, self._step, out=want)
        self._torque += want
        return self.tau
