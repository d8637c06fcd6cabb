"""Value-guided impedance assistance (Algorithm 2), for both arms. NumPy only.

Policy tick (every ``dt_pi``): ``a_assist = pi(s)``, ``Q~ = norm(Q(s, a_tele))``;
per arm the follower increment ``a_assist * dt_pi`` maps to the leader through
``S^-1``, saturated per joint at ``dq_max``: ``dq_des = sat(S^-1 a_assist dt_pi) / dt_pi``;
the intensity is ``g = clip(2 sigmoid(kappa (tau_g - Q~)) - 1, 0, 1)``. As printed, the
paper's ``clip(sigmoid(.), 0, 1)`` never clips and gives ``g = 1/2`` at ``Q~ = tau_g``; the
odd-symmetric form used here is exactly zero for ``Q~ >= tau_g`` (transparent when
safe: with ``K_min = 0`` only the damping remains) and rises as steeply below it.

Servo tick (every ``dt_s``): ``g`` is low-passed; ``K_v = K_min + g (K_max - K_min)``;
``tau_guide = K_v (dq_des - dq_l) - D_0 dq_l``, saturated at ``tau_max`` and rate-limited.

Whatever goes wrong (non-finite state or model output, a policy output older than the
watchdog, no model), the guidance's target intensity and reference go to zero and the
filter and the rate limit take the torque there smoothly; the torque never exceeds
``tau_max`` nor changes faster than ``tau_rate``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from teleguide.arms import N_JOINTS, SIDES
from teleguide.assist.model import AssistModel
from teleguide.errors import ConfigError


@dataclass(frozen=True)
class GuidanceConfig:
    """Algorithm 2's parameters, with the paper's names (leader joints are small servos)."""

    K_min: float = 0.0  # Nm s/rad, stiffness of the velocity attractor when safe
    # Nm s/rad, when the score says failure. 1, above the 0.2-0.5 starting range the
    # design began from: chosen on peg validation operators, where 0.3 left more jams
    # than 1 and 2 did no better (docs/results.md, "How the defaults were chosen").
    K_max: float = 1.0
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

    def __post_init__(self) -> None:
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
        if self.fixed_g is not None and not 0 <= self.fixed_g <= 1:
            raise ConfigError(f"GuidanceConfig.fixed_g must be in [0, 1]; got {self.fixed_g}")


@dataclass
class PolicyOutput:
    """What the last policy tick decided (logged per frame)."""

    t: float = -math.inf
    valid: bool = False  # False: no model, or a non-finite input or output
    q_norm: float = float("nan")
    g: float = 0.0
    a_assist: np.ndarray = field(default_factory=lambda: np.zeros(2 * (N_JOINTS + 1)))
    dq_des: dict[str, np.ndarray] = field(
        default_factory=lambda: {s: np.zeros(N_JOINTS) for s in SIDES}
    )


def intensity(q_norm: float, tau_g: float, kappa: float) -> float:
    """``g = clip(2 sigmoid(kappa (tau_g - Q~)) - 1, 0, 1)``: 0 at and above ``tau_g``."""
    z = max(min(kappa * (tau_g - q_norm), 50.0), -50.0)
    return min(max(2.0 / (1.0 + math.exp(-z)) - 1.0, 0.0), 1.0)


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
        self.output = PolicyOutput()
        self.g_filtered = 0.0
        # Both arms as rows of one array: a servo tick is a handful of NumPy calls.
        self._torque = np.zeros((len(SIDES), N_JOINTS))
        self.tau = {s: self._torque[i] for i, s in enumerate(SIDES)}  # row views
        self._dq, self._want = np.zeros_like(self._torque), np.zeros_like(self._torque)
        self._dq_des = np.zeros_like(self._torque)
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
        q, _, a_assist = self.model.evaluate(s[None], a[None], failure=False)
        a_assist = np.asarray(a_assist, dtype=float)[0]
        calibration = self.model.calibration
        q_raw = float(q[0])  # checked raw: normalising would clip an infinite score to 1
        q_norm = q_raw if calibration is None else float(calibration.normalise(q_raw))
        if not (math.isfinite(q_raw) and math.isfinite(q_norm) and np.isfinite(a_assist).all()):
            self.faults += 1
            self.output = out
            return out
        out.valid, out.q_norm, out.a_assist = True, q_norm, a_assist
        out.g = c.fixed_g if c.fixed_g is not None else intensity(q_norm, self.tau_g, c.kappa)
        step = a_assist[self._joints] * self._step_gain  # S^-1 a_assist dt_pi, both arms
        np.minimum(step, c.dq_max, out=step)
        np.maximum(step, -c.dq_max, out=step)
        step /= c.dt_pi
        self._dq_des[:] = step.reshape(self._dq_des.shape)
        n = N_JOINTS
        out.dq_des = {side: step[n * i : n * i + n] for i, side in enumerate(SIDES)}
        self.output = out
        return out

    def servo_tick(self, t: float, dq_leader: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Guidance torque per leader (Nm), bounded in size and rate."""
        c, out = self.config, self.output
        active = out.valid and t - out.t <= c.watchdog_periods * c.dt_pi
        self.g_filtered += self._alpha * ((out.g if active else 0.0) - self.g_filtered)
        k_v = c.K_min + self.g_filtered * (c.K_max - c.K_min)
        dq, want = self._dq, self._want
        dq[0], dq[1] = dq_leader[SIDES[0]], dq_leader[SIDES[1]]
        if active and math.isfinite(float(np.vdot(dq, dq))):
            # K_v (dq_des - dq_l) - D_0 dq_l, as K_v dq_des - (K_v + D_0) dq_l
            np.multiply(dq, -(k_v + c.D_0), out=want)
            want += k_v * self._dq_des
            np.minimum(want, c.tau_max, out=want)
            np.maximum(want, -c.tau_max, out=want)
        else:
            want[:] = 0.0  # stale, faulty or no reading: the guidance decays to nothing
        want -= self._torque  # the change asked for, rate-limited
        np.minimum(want, self._step, out=want)
        np.maximum(want, -self._step, out=want)
        self._torque += want
        return self.tau
