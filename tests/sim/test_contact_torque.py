"""Contact-only external torque equals J^T F of the contacts and excludes joint friction."""

import mujoco
import numpy as np
import pytest

from teleguide.demo import BLOCK_HEIGHT, add_block
from teleguide.robot.arm import XARM7_HOME
from teleguide.robot.kinematics import ArmKinematics
from teleguide.sim.backend import PlatformConfig, SimPlatform
from teleguide.sim.scene import build_follower_scene


def _jt_f(model, data, arm_dofs, arm_bodies):
    """Torque the contacts apply to the arm's joints, from each contact's own force."""
    tau = np.zeros(model.nv)
    f6 = np.zeros(6)
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    for i in range(data.ncon):
        c = data.contact[i]
        b1, b2 = model.geom_bodyid[c.geom1], model.geom_bodyid[c.geom2]
        mujoco.mj_contactForce(model, data, i, f6)
        frame = c.frame.reshape(3, 3)
        force, torque = frame.T @ f6[:3], frame.T @ f6[3:]  # acting on geom2, world frame
        for body, sign in ((b2, 1.0), (b1, -1.0)):
            if body in arm_bodies:
                mujoco.mj_jac(model, data, jacp, jacr, c.pos, body)
                tau += sign * (jacp.T @ force + jacr.T @ torque)
    return tau[arm_dofs]


@pytest.fixture(scope="module")
def pressed():
    """Left gripper pushed 3 cm into the block by its servos, then held there."""
    scene = build_follower_scene(add_objects=add_block)
    platform = SimPlatform(PlatformConfig(), follower_scene=scene)
    robot = platform.robot()
    kin = ArmKinematics()
    pos, rot = kin.fk(XARM7_HOME)
    target = pos.copy()
    target[2] = BLOCK_HEIGHT - 0.03  # base frame: the arm base sits on the table
    q_target = kin.ik(target, rot, q_init=XARM7_HOME).q
    act = platform.model.actuator_actadr[platform.arm_servos["left"]]
    for _ in range(1500):
        v = 2.0 * (q_target - platform.data.act[act])
        robot.send_action({"left_joint.vel": v, "left_gripper.pos": np.array([1.0])})
        platform.step()
    return platform, robot


def test_arm_is_in_contact_with_the_block(pressed):
    platform, _ = pressed
    m, d = platform.model, platform.data
    block = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "block")
    assert any(block in (c.geom1, c.geom2) for c in d.contact[: d.ncon])


def test_contact_torque_equals_jacobian_transpose_of_contact_forces(pressed):
    platform, robot = pressed
    m, d = platform.model, platform.data
    # The solver's forces belong to the state before the last integration; recompute
    # the constraint state at the current one so that both sides see the same contacts.
    mujoco.mj_forward(m, d)
    platform.contact.update(d)
    obs = robot.get_observation()
    dofs = m.jnt_dofadr[platform.arm_joints["left"]]
    arm_bodies = {b for b in range(m.nbody) if m.body(b).name.startswith("left_") and b > 0} - {
        m.body("left_mount").id
    }
    on_arm = _jt_f(m, d, dofs, arm_bodies)
    assert np.abs(on_arm).max() > 1.0  # a real push, not noise
    # tau_ext is what the joints exert against the contact: minus what contacts apply.
    np.testing.assert_allclose(obs["left_joint.tau_ext"], -on_arm, atol=1e-6, rtol=1e-6)


def test_contact_torque_excludes_friction_and_limit_rows(pressed):
    platform, robot = pressed
    m, d = platform.model, platform.data
    mujoco.mj_forward(m, d)
    platform.contact.update(d)
    dofs = m.jnt_dofadr[platform.arm_joints["left"]]
    tau_ext = robot.get_observation()["left_joint.tau_ext"]
    all_constraints = d.qfrc_constraint[dofs]
    non_contact = all_constraints + tau_ext  # qfrc_constraint = contact part + the rest
    frictional = np.isin(d.efc_type, [mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF])
    assert frictional.any()
    print("contact-only", tau_ext, "\nall constraint rows", -all_constraints)
    assert np.abs(non_contact).max() > 0.1  # joint friction is there, and left out


def test_contact_rows_are_the_tail_of_the_constraint_rows(pressed):
    """ContactTorque relies on MuJoCo ordering rows equality, friction, limit, contact."""
    platform, _ = pressed
    m, d = platform.model, platform.data
    mujoco.mj_forward(m, d)
    first_contact = d.ne + d.nf + d.nl
    contact_types = {
        int(mujoco.mjtConstraint.mjCNSTR_CONTACT_FRICTIONLESS),
        int(mujoco.mjtConstraint.mjCNSTR_CONTACT_PYRAMIDAL),
        int(mujoco.mjtConstraint.mjCNSTR_CONTACT_ELLIPTIC),
    }
    assert d.nefc > first_contact > 0
    assert {int(t) for t in d.efc_type[first_contact : d.nefc]} <= contact_types
    assert not {int(t) for t in d.efc_type[:first_contact]} & contact_types
