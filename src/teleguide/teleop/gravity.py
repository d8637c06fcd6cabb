"""Gravity compensation of the leader arms, computed from the leader model."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from teleguide._indexing import fast_index
from teleguide.errors import ConfigError


class GravityCompensation:
    """``tau_g(q) = gain * g(q)``, the joint torques that hold a leader still.

    Runs recursive Newton-Euler (``mj_rne`` with zero velocity and acceleration) on a
    private copy of the leader model's data, as a FACTR/GELLO leader does from its URDF.
    """

    def __init__(self, model: mujoco.MjModel, dofs: dict[str, np.ndarray], gain: float = 1.0):
        if not np.isfinite(gain) or gain < 0:
            raise ConfigError(f"gravity compensation gain must be finite and >= 0; got {gain}")
        self.model = model
        self.data = mujoco.MjData(model)
        self.dofs = dofs
        self.gain = float(gain)
        self._qfrc = np.zeros(model.nv)
        self.out = {side: np.zeros(len(d)) for side, d in dofs.items()}
        # Per side: where its angles go, where its torques come from, the array it fills.
        self._plan = [
            (side, fast_index(model.jnt_qposadr[model.dof_jntid[d]]), fast_index(d), self.out[side])
            for side, d in dofs.items()
        ]

    def update(self, qpos: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Compensation torque per side for leader joint angles ``qpos`` (non-finite
        angles give zero torque on that side rather than a wild one)."""
        d, bad = self.data, []
        for side, adr, _, _ in self._plan:
            q = qpos[side]
            if math.isfinite(q @ q):  # any NaN or inf poisons the dot product
                d.qpos[adr] = q
            else:
                d.qpos[adr] = 0.0
                bad.append(side)
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_comPos(self.model, d)
        mujoco.mj_rne(self.model, d, 0, self._qfrc)
        for side, _, dofs, row in self._plan:
            np.multiply(self._qfrc[dofs], self.gain if side not in bad else 0.0, out=row)
        return self.out
