"""Forward kinematics, Jacobians and damped-least-squares IK of one arm, using MuJoCo.

Each :class:`ArmKinematics` owns a one-arm model and its own ``MjData``, so solving IK
never disturbs a running simulation. Poses are expressed in the arm's base frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from teleguide.robot.arm import XARM7_HOME
from teleguide.robot.follower import FollowerConfig, add_follower


def _as_slice(indices: np.ndarray) -> slice | np.ndarray:
    """``indices`` as the slice they are when they run consecutively, else themselves."""
    if len(indices) and np.array_equal(indices, np.arange(indices[0], indices[0] + len(indices))):
        return slice(int(indices[0]), int(indices[0]) + len(indices))
    return indices


@dataclass(frozen=True)
class IKConfig:
    """Damped-least-squares settings."""

    damping: float = 1e-2  # lambda; larger is steadier near singularities, slower
    # Seeded nearby, as the operator's path knots are, a reachable target converges in
    # 2-7 iterations (seeded at home, 99% of the workspace within 55); an unreachable one
    # (a part seen out of reach) has stopped improving by then: past 50 its error moves
    # by under 1% while the posture term drifts the joints, so more only spends time.
    max_iters: int = 60
    pos_tol: float = 5e-4  # m
    rot_tol: float = 5e-3  # rad
    max_step: float = 0.2  # rad per iteration, keeps the linearisation honest
    rot_weight: float = 0.3  # metres per radian when position and orientation are mixed
    # Null-space pull toward a natural posture and away from joint limits, per
    # iteration: keeps a 7-DoF arm out of folded branches that run into a limit later.
    posture_gain: float = 0.05
    limit_margin: float = 0.35  # rad from a limit where the push away starts


@dataclass(frozen=True)
class IKResult:
    """Solution of an IK query and how close it got."""

    q: np.ndarray
    pos_error: float
    rot_error: float
    iterations: int
    converged: bool


class ArmKinematics:
    """FK/Jacobian/IK of one follower arm at its tool centre point."""

    def __init__(self, config: FollowerConfig = FollowerConfig(), site: str = "tcp") -> None:
        spec = mujoco.MjSpec()
        spec.compiler.degree = False
        handles = add_follower(spec, spec.worldbody, "", config, contype=0, conaffinity=0)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.n = config.arm.n_joints
        self.site_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, site)
        if self.site_id < 0:
            raise KeyError(f"unknown site {site!r}")
        ids = [
            mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in handles.arm.joints
        ]
        self.qadr = np.array([self.model.jnt_qposadr[j] for j in ids])
        self.dadr = np.array([self.model.jnt_dofadr[j] for j in ids])
        self.lower = self.model.jnt_range[ids, 0].copy()
        self.upper = self.model.jnt_range[ids, 1].copy()
        self.q_nominal = XARM7_HOME.copy()
        self._jacp = np.zeros((3, self.model.nv))
        self._jacr = np.zeros((3, self.model.nv))
        # The arm's qpos entries as the slice they are where they run consecutively: a
        # slice assigns in a fraction of a fancy index's time.
        self._qpos = _as_slice(self.qadr)

    def _checked(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (self.n,):
            raise ValueError(f"expected {self.n} joint angles, got shape {q.shape}")
        if not np.isfinite(q).all():
            raise ValueError("joint angles must be finite")
        return q

    def _set(self, q: np.ndarray) -> None:
        self._pose(self._checked(q))

    def _pose(self, q: np.ndarray) -> None:
        """Kinematics at angles already known to be valid."""
        self.data.qpos[self._qpos] = q
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)

    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tool position (3,) and rotation matrix (3, 3) for joint angles ``q``."""
        self._set(q)
        return self.data.site_xpos[self.site_id].copy(), self.data.site_xmat[self.site_id].reshape(
            3, 3
        ).copy()

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Geometric Jacobian (6, n): linear rows then angular rows, world-aligned."""
        self._set(q)
        return self._site_jacobian()

    def fk_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tool position (3,) and geometric Jacobian (6, n) for joint angles ``q``, from one
        kinematics pass."""
        self._set(q)
        return self.data.site_xpos[self.site_id].copy(), self._site_jacobian()

    def _site_jacobian(self) -> np.ndarray:
        mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, self.site_id)
        return np.vstack([self._jacp[:, self.dadr], self._jacr[:, self.dadr]])

    def ik(
        self,
        target_pos: np.ndarray,
        target_rot: np.ndarray | None = None,
        q_init: np.ndarray | None = None,
        config: IKConfig = IKConfig(),
    ) -> IKResult:
        """Damped least squares toward a position (and optionally a rotation matrix).

        Steps are clipped to ``max_step`` and joints to their limits; the result reports
        the remaining error rather than raising when the target is out of reach.
        """
        target_pos = np.asarray(target_pos, dtype=float)
        if target_pos.shape != (3,) or not np.all(np.isfinite(target_pos)):
            raise ValueError("target_pos must be a finite 3-vector")
        q = (
            np.clip(self._checked(q_init), self.lower, self.upper)
            if q_init is not None
            else XARM7_HOME.copy()
        )
        target_quat = None
        if target_rot is not None:
            target_quat = np.zeros(4)
            mujoco.mju_mat2Quat(target_quat, np.asarray(target_rot, dtype=float).ravel())
        quat, err_rot = np.zeros(4), np.zeros(3)
        pos_err = rot_err = np.inf
        rows = 3 if target_quat is None else 6
        regulariser = config.damping**2 * np.eye(rows)
        eye_joints = np.eye(self.n)
        jac, J, err = np.zeros((6, self.n)), np.zeros((rows, self.n)), np.zeros(rows)
        m, gain = config.limit_margin, config.posture_gain
        low_start, high_start = self.lower + m, self.upper - m
        site_pos = self.data.site_xpos[self.site_id]  # views: the kinematics refill them
        site_mat = self.data.site_xmat[self.site_id].reshape(3, 3)
        for it in range(1, config.max_iters + 1):
            self._pose(q)  # q stays finite and of its shape in here: no checks per step
            mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, self.site_id)
            np.take(self._jacp, self.dadr, axis=1, out=jac[:3])
            np.take(self._jacr, self.dadr, axis=1, out=jac[3:])
            err_pos = err[:3]
            np.subtract(target_pos, site_pos, out=err_pos)
            pos_err = math.sqrt(err_pos @ err_pos)
            J[:3] = jac[:3]
            if target_quat is not None:
                mujoco.mju_mat2Quat(quat, site_mat.ravel())
                mujoco.mju_subQuat(err_rot, target_quat, quat)
                rot_err = math.sqrt(err_rot @ err_rot)
                # mju_subQuat gives the error in the tool frame; the Jacobian is world-aligned.
                np.multiply(site_mat @ err_rot, config.rot_weight, out=err[3:])
                np.multiply(jac[3:], config.rot_weight, out=J[3:])
            else:
                rot_err = 0.0
            if pos_err < config.pos_tol and rot_err < config.rot_tol:
                return IKResult(
                    q=q, pos_error=pos_err, rot_error=rot_err, iterations=it, converged=True
                )
            pinv = J.T @ np.linalg.inv(J @ J.T + regulariser)
            dq = pinv @ err
            if gain > 0:
                # Pull toward home, plus a push away from any joint within the margin of
                # a limit (clip(x, 0, m) written as min(max(x, 0), m): fewer calls).
                near_low = np.minimum(np.maximum(low_start - q, 0.0), m) / m
                near_high = np.minimum(np.maximum(q - high_start, 0.0), m) / m
                grad = gain * (self.q_nominal - q) + 0.2 * (near_low - near_high)
                dq += (eye_joints - pinv @ J) @ grad
            step = float(np.abs(dq).max())
            if step > config.max_step:
                dq *= config.max_step / step
            q = np.minimum(np.maximum(q + dq, self.lower), self.upper)
        pos, rot = self.fk(q)
        pos_err = float(np.linalg.norm(target_pos - pos))
        if target_quat is not None:
            mujoco.mju_mat2Quat(quat, rot.ravel())
            mujoco.mju_subQuat(err_rot, target_quat, quat)
            rot_err = float(np.linalg.norm(err_rot))
        converged = pos_err < config.pos_tol and rot_err < config.rot_tol
        return IKResult(
            q=q,
            pos_error=pos_err,
            rot_error=rot_err,
            iterations=config.max_iters,
            converged=converged,
        )
