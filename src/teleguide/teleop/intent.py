"""Teleoperators without a leader arm: the operator's intent read directly (``human``),
or through a tracked VR controller with jitter, latency and IK (``vr``).

Both take the same simulated operator as the leader methods do; only the device
between the intent and the follower differs, and neither renders any torque.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass

import mujoco
import numpy as np

from teleguide.arms import N_JOINTS, SIDES
from teleguide.robot.coupling import JointCoupling
from teleguide.robot.kinematics import ArmKinematics, IKConfig
from teleguide.teleop.interfaces import Teleoperator, check_keys


@dataclass(frozen=True)
class VRConfig:
    """Hand-pose tracking of a consumer VR headset and controllers."""

    latency: float = 0.08  # s, tracking + rendering + network, beyond the hand's own
    rate: float = 100.0  # Hz, tracking updates
    jitter_pos: float = 0.0015  # m, per-update position noise (std)
    jitter_rot: float = 0.008  # rad, per-update orientation noise (std)
    smoothing_hz: float = 15.0  # first-order filter on the tracked pose, as VR stacks do


class IntentTeleoperator(Teleoperator):
    """Leader-space angles straight from the operator's intention (``human``), or
    filtered through :class:`VRConfig` (``vr``) when ``vr`` is given."""

    name = "intent"

    def __init__(
        self,
        couplings: Mapping[str, JointCoupling],
        q_home: Mapping[str, np.ndarray],
        servo_dt: float,
        vr: VRConfig | None = None,
        rng: np.random.Generator | None = None,
    ) -> None:
        self.couplings, self.vr, self.dt = couplings, vr, servo_dt
        self.rng = rng or np.random.default_rng(0)
        self._act = {k: np.zeros(s) for k, s in self.action_features.items()}
        self._feedback = self.feedback_features
        self.intent = {s: np.array(q_home[s], dtype=float) for s in SIDES}
        self.grip = dict.fromkeys(SIDES, 0.0)
        self._out = {s: self.intent[s].copy() for s in SIDES}
        self._vel = {s: np.zeros(N_JOINTS) for s in SIDES}
        self.t = 0.0
        if vr is not None:
            self._kin = {s: ArmKinematics() for s in SIDES}
            self._ik = IKConfig(max_iters=25)
            self._every = max(1, round(1.0 / (vr.rate * servo_dt)))
            self._delay = max(1, round(vr.latency / servo_dt))
            # Per side, (intent pose, grip) samples; the oldest is the delayed one.
            self._history: dict[str, deque[tuple[np.ndarray, float]]] = {
                s: deque(maxlen=self._delay + 1) for s in SIDES
            }
            for s in SIDES:
                self._history[s].append((self.intent[s].copy(), 0.0))
            self._ticks = 0
            self._alpha = 1.0 - np.exp(-2 * np.pi * vr.smoothing_hz * servo_dt)
            # Velocity from the smoothed pose is spiky after each sample: filter it again.
            self._alpha_v = 1.0 - np.exp(-2 * np.pi * 0.3 * vr.smoothing_hz * servo_dt)
            self._tracked = {s: self.intent[s].copy() for s in SIDES}

    def set_intent(self, side: str, q_leader: np.ndarray, grip: float) -> None:
        """The operator's intended leader-space angles and trigger closure now."""
        if side not in SIDES:
            raise KeyError(f"unknown side {side!r}; expected one of {SIDES}")
        if np.isfinite(q_leader).all():
            self.intent[side][:] = q_leader
        if np.isfinite(grip):
            self.grip[side] = float(min(max(grip, 0.0), 1.0))

    def advance(self) -> None:
        """One servo tick of the device (call once per tick, after :meth:`set_intent`)."""
        if self.vr is None:
            for s in SIDES:
                self._vel[s] = (self.intent[s] - self._out[s]) / self.dt
                self._out[s][:] = self.intent[s]
            return
        for s in SIDES:
            self._history[s].append((self.intent[s].copy(), self.grip[s]))
            # The filtered output moves every tick toward the last tracked sample.
            previous = self._out[s].copy()
            self._out[s] += self._alpha * (self._tracked[s] - self._out[s])
            rate = (self._out[s] - previous) / self.dt
            self._vel[s] += self._alpha_v * (rate - self._vel[s])
        self._ticks += 1
        if self._ticks % self._every:
            return
        for s in SIDES:
            delayed, _ = self._history[s][0]
            S, kin = self.couplings[s], self._kin[s]
            pos, rot = kin.fk(S.to_follower(delayed))
            pos = pos + self.rng.normal(0, self.vr.jitter_pos, 3)
            axis = self.rng.normal(size=3)
            axis /= np.linalg.norm(axis) + 1e-12
            noise = np.zeros(4)
            mujoco.mju_axisAngle2Quat(noise, axis, self.rng.normal(0, self.vr.jitter_rot))
            rmat = np.zeros(9)
            mujoco.mju_quat2Mat(rmat, noise)
            seed = S.to_follower(self._out[s])
            q_f = kin.ik(pos, rmat.reshape(3, 3) @ rot, q_init=seed, config=self._ik).q
            self._tracked[s] = S.to_leader(q_f)

    def get_action(self) -> dict[str, np.ndarray]:
        """See :meth:`Teleoperator.get_action`."""
        for s in SIDES:
            self._act[f"{s}_joint.pos"][:] = self._out[s]
            self._act[f"{s}_joint.vel"][:] = self._vel[s]
            grip = self.grip[s] if self.vr is None else self._history[s][0][1]
            self._act[f"{s}_gripper.pos"][0] = grip
        return self._act

    def send_feedback(self, feedback: Mapping[str, np.ndarray]) -> None:
        """No actuators: feedback is checked and dropped."""
        check_keys(feedback, self._feedback, "feedback")
