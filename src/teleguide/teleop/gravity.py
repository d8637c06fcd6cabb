"""Gravity compensation of the leader arms, computed from the leader model."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from teleguide._indexing import fast_index


class GravityCompensation:
    """``tau_g(q) = gain * g(q)``, the joint torques that hold a leader still.

    Runs recursive Newton-Euler (``mj_rne`` with zero velocity and acceleration) on a
    private copy of the leader model's data, as a FACTR/GELLO leader does from its URDF.
    """

    def __init__(self, model: mujoco.MjModel, dofs: dict[str, np.ndarray], gain: float = 1.0):
        if not np.isfinite(gain) or gain < 0:
            raise ValueError("gravity compensation gain must be finite and >= 0")
        self.model = model
        self.data = mujoco.MjData(model)
        self.dofs = dofs
        self.gain = float(gain)
        self._qfrc = np.zeros(model.nv)
        self._qadr = {s: fast_index(model.jnt_qposadr[model.dof_jntid[d]]) for s, d in dofs.items()}
        self._dofs = {s: fast_index(d) for s, d in dofs.items()}
        self.out = {side: np.zeros(len(d)) for side, d in dofs.items()}

    def update(self, qpos: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Compensation torque per side for leader joint angles ``qpos`` (non-finite
        angles give zero torque on that side rather than a wild one)."""
        d, gains = self.data, {}
        for side, adr in self._qadr.items():
            q = qpos[side]
            ok = math.isfinite(q @ q)  # any NaN or inf poisons the dot product
            d.qpos[adr] = q if ok else 0.0
            gains[side] = self.gain if ok else 0.0
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_comPos(self.model, d)
        mujoco.mj_rne(self.model, d, 0, self._qfrc)
        for side, dofs in self._dofs.items():
            np.multiply(self._qfrc[dofs], gains[side], out=self.out[side])
        return self.out
