"""How the simulated hand gives under a torque on the leader it holds still.

:func:`hold_still` applies a constant torque to one leader (gravity-compensated, no
tremor) while an operator's relaxed hand holds the handle where it is, and returns how far
each joint has moved when it settles. Relaxed: the hand does not co-contract against the
torque (it would, up to ``stiffening_max``, within a few tenths of a second), so what is
measured is the impedance itself. It measures the instrument itself: the examples and the
tests read the hand's impedance through it, by simulation rather than by formula.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import mujoco
import numpy as np

from teleguide.arms import N_JOINTS
from teleguide.robot.kinematics import ArmKinematics
from teleguide.sim.backend import SimPlatform
from teleguide.sim.hand import HandImpedance, Hands
from teleguide.sim.operator import ArmOperator, OperatorParams
from teleguide.teleop.gravity import GravityCompensation

LOCKED_ARMATURE = 1e6  # kg m^2 on a locked joint: no torque the hand applies moves it


def hold_still(
    params: OperatorParams | None,
    applied: np.ndarray,
    seconds: float = 3.0,
    locked: Sequence[int] = (),
    platform: SimPlatform | None = None,
    side: str = "left",
    joint_stiffness: float = 30.0,
) -> np.ndarray:
    """Displacement (rad, per leader joint) of the ``side`` leader, from where it starts
    (the home pose), after ``seconds`` under the constant torque ``applied`` (Nm, 7).

    ``params`` is the operator whose hand holds the handle still; None holds it with the
    joint-space spring this hand replaced (``joint_stiffness`` Nm/rad on every joint, a
    hundredth of it in Nm s/rad). The joints in ``locked`` do not move.
    """
    platform = platform or SimPlatform()
    platform.reset()
    lm, ld = platform.leader_model, platform.leader_data
    dofs = platform.dadr(lm, platform.leader_joints[side])
    qadr = platform.qadr(lm, platform.leader_joints[side])
    hands = None
    if params is not None:
        platform.set_hand_mass(params.hand_mass)
        still = replace(params, tremor=0.0, stiffening_max=1.0)
        arm = ArmOperator(
            still, [], platform.couplings[side], ArmKinematics(), np.zeros(3), np.eye(3),
            np.random.default_rng(0),
        )  # fmt: skip
        hands = Hands([arm], HandImpedance.on_leaders(platform, [params], [side]))
    gravity = GravityCompensation(platform.gravity_model, {side: dofs})
    applied = np.asarray(applied, dtype=float)
    if applied.shape != (N_JOINTS,):
        raise ValueError(f"applied torque must have {N_JOINTS} entries; got {applied.shape}")
    q0 = ld.qpos[qadr].copy()
    armature = lm.dof_armature.copy()
    lm.dof_armature[dofs[list(locked)]] = LOCKED_ARMATURE
    try:
        for k in range(int(seconds / platform.dt)):
            q, dq = ld.qpos[qadr], ld.qvel[dofs]
            if hands is not None:
                tau = hands.torque(k * platform.dt, q[None], dq[None])[0].copy()
            else:
                tau = joint_stiffness * (q0 - q) - 0.01 * joint_stiffness * dq
            tau += gravity.update({side: q})[side]
            ld.qfrc_applied[dofs] = tau + applied
            mujoco.mj_step(lm, ld)
    finally:
        lm.dof_armature[:] = armature
    return ld.qpos[qadr] - q0


def null_direction(platform: SimPlatform, side: str = "left") -> np.ndarray:
    """The leader's self-motion at its current pose: the unit joint direction that moves
    neither the handle nor its orientation."""
    lm, ld = platform.leader_model, platform.leader_data
    mujoco.mj_forward(lm, ld)
    impedance = HandImpedance.on_leaders(platform, [OperatorParams()], [side])
    impedance.refresh()
    return impedance.null[0].copy()
