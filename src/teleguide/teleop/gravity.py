"""Gravity compensation of the leader arms, computed from the leader model."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from teleguide._indexing import fast_index, grid_view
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
        self.sides = tuple(dofs)
        self.gain = float(gain)
        self._qfrc = np.zeros(model.nv)
        qadr = {side: model.jnt_qposadr[model.dof_jntid[d]] for side, d in dofs.items()}
        # Sides of one joint count are also served as the rows of one array
        # (:meth:`update_rows`); ``out``'s entries are then views of its rows.
        self._rows: np.ndarray | None = None
        if len({len(d) for d in dofs.values()}) == 1:
            self._rows = np.zeros((len(dofs), len(next(iter(dofs.values())))))
            self.out = {side: self._rows[i] for i, side in enumerate(dofs)}
            self._qpos_rows = grid_view(self.data.qpos, np.stack(list(qadr.values())), "joints")
            self._qfrc_rows = grid_view(self._qfrc, np.stack(list(dofs.values())), "dofs")
        else:
            self.out = {side: np.zeros(len(d)) for side, d in dofs.items()}
        # Per side: where its angles go, where its torques come from, the array it fills.
        self._plan = [
            (side, fast_index(qadr[side]), fast_index(d), self.out[side])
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
        self._compute()
        for side, _, dofs, row in self._plan:
            np.multiply(self._qfrc[dofs], self.gain if side not in bad else 0.0, out=row)
        return self.out

    def update_rows(self, q: np.ndarray) -> np.ndarray:
        """:meth:`update` for angles given as one row per side, in ``sides`` order; the
        torques, one row per side, in an array the next call reuses (``out``'s entries
        are views of its rows). Needs sides of one joint count."""
        if self._rows is None or q.shape != self._rows.shape:
            raise ValueError(
                f"update_rows needs one row per side of one joint count; got {q.shape}"
            )
        if not math.isfinite(float(np.vdot(q, q))):  # a side is non-finite: side by side
            self.update(dict(zip(self.sides, q, strict=True)))
            return self._rows
        self._qpos_rows[...] = q
        self._compute()
        np.multiply(self._qfrc_rows, self.gain, out=self._rows)
        return self._rows

    def _compute(self) -> None:
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        mujoco.mj_rne(self.model, self.data, 0, self._qfrc)
