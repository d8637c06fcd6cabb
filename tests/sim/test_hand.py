"""The simulated hand's impedance at the leader's handle: stiff at the shoulder, soft at
the wrist, free in the self-motion, stiffening under a disturbance, yielding to a cue."""

from dataclasses import replace

import mujoco
import numpy as np
import pytest

from teleguide.arms import N_JOINTS
from teleguide.diagnostics.hand import hold_still, null_direction
from teleguide.robot.arm import XARM7_HOME
from teleguide.robot.kinematics import ArmKinematics
from teleguide.sim.backend import SimPlatform, make_sim_session
from teleguide.sim.hand import HandImpedance, Hands, Stiffening, hand_matrices
from teleguide.sim.operator import SKILLS, ArmOperator
from teleguide.sim.script import Waypoint

EXPERT = SKILLS["expert"]


@pytest.fixture(scope="module")
def platform():
    return SimPlatform()


def _step(joint: int, torque: float = 0.8) -> np.ndarray:
    applied = np.zeros(N_JOINTS)
    applied[joint] = torque
    return applied


@pytest.mark.parametrize("joint", [4, 5, 6])
def test_a_wrist_joint_gives_tenths_of_a_radian_under_0_8_nm(platform, joint):
    """0.8 Nm on one wrist joint (the others held) turns it 0.15-0.6 rad, as a person's
    wrist of 1.5-4 Nm/rad would; with every joint free, too."""
    others = [k for k in range(N_JOINTS) if k != joint]
    alone = hold_still(EXPERT, _step(joint), locked=others, platform=platform)[joint]
    free = hold_still(EXPERT, _step(joint), platform=platform)[joint]
    assert 0.15 <= alone <= 0.6
    assert 0.15 <= free <= 0.6


@pytest.mark.parametrize("joint", [0, 1])
def test_a_shoulder_joint_gives_hundredths_under_0_8_nm(platform, joint):
    """The same step on a shoulder joint (the others held) meets the arm's endpoint
    stiffness through the lever of the whole arm: under 0.05 rad."""
    others = [k for k in range(N_JOINTS) if k != joint]
    assert abs(hold_still(EXPERT, _step(joint), locked=others, platform=platform)[joint]) < 0.05


def test_the_self_motion_is_ten_times_freer_than_under_the_old_hand(platform):
    """A grasp does not hold the leader's self-motion: 0.1 Nm along it moves the leader
    at least 10x as far as the old joint-space hand (30 Nm/rad on every joint) did."""
    null = null_direction(platform)
    new = np.linalg.norm(hold_still(EXPERT, 0.1 * null, platform=platform))
    old = np.linalg.norm(hold_still(None, 0.1 * null, platform=platform))
    assert old == pytest.approx(0.1 / 30, rel=0.1)
    assert new >= 10 * old


def test_the_self_motion_moves_neither_the_handle_nor_its_orientation(platform):
    """The null direction is what its name says: J n = 0."""
    null = null_direction(platform)
    lm, ld = platform.leader_model, platform.leader_data
    jacp, jacr = np.zeros((3, lm.nv)), np.zeros((3, lm.nv))
    mujoco.mj_jacBody(lm, ld, jacp, jacr, int(platform.hand_bodies[0]))
    dofs = platform.dadr(lm, platform.leader_joints["left"])
    assert np.abs(jacp[:, dofs] @ null).max() < 1e-9
    assert np.abs(jacr[:, dofs] @ null).max() < 1e-9
    assert np.linalg.norm(null) == pytest.approx(1.0)


def test_the_self_motion_follows_the_pose_continuously(platform):
    """Refreshed along a smooth path, each self-motion is the last carried onto the new
    null space: still one (J n = 0, unit) and never flipped, as an SVD's sign can."""
    lm, ld = platform.leader_model, platform.leader_data
    impedance = HandImpedance.on_leaders(platform, [EXPERT] * 2)
    start = ld.qpos.copy()
    jacp, jacr = np.zeros((3, lm.nv)), np.zeros((3, lm.nv))
    previous = None
    for step in range(40):
        ld.qpos[:] = start + 0.01 * step * np.sin(np.arange(lm.nq))  # 0.4 rad in 40 steps
        mujoco.mj_forward(lm, ld)
        impedance.refresh()
        for i, side in enumerate(("left", "right")):
            mujoco.mj_jacBody(lm, ld, jacp, jacr, int(platform.hand_bodies[i]))
            dofs = platform.dadr(lm, platform.leader_joints[side])
            null = impedance.null[i]
            assert np.abs(np.vstack([jacp[:, dofs], jacr[:, dofs]]) @ null).max() < 1e-9
            assert np.linalg.norm(null) == pytest.approx(1.0)
        if previous is not None:
            assert np.einsum("ij,ij->i", impedance.null, previous).min() > 0.99
        previous = impedance.null.copy()
    platform.reset()


@pytest.mark.parametrize("skill", list(SKILLS))
def test_joint_impedance_is_symmetric_positive_semidefinite_at_random_poses(platform, skill):
    rng = np.random.default_rng(7)
    lm, ld = platform.leader_model, platform.leader_data
    impedance = HandImpedance.on_leaders(platform, [SKILLS[skill]] * 2)
    for _ in range(20):
        for side in ("left", "right"):
            joints = platform.leader_joints[side]
            lo, hi = lm.jnt_range[joints].T
            ld.qpos[platform.qadr(lm, joints)] = rng.uniform(np.maximum(lo, -3), np.minimum(hi, 3))
        mujoco.mj_forward(lm, ld)
        impedance.refresh()
        for matrix in (impedance.K, impedance.B):
            np.testing.assert_allclose(matrix, np.swapaxes(matrix, 1, 2), atol=1e-9)
            assert np.linalg.eigvalsh(matrix).min() > -1e-9
    platform.reset()


def test_the_stiff_axis_runs_along_the_shoulder_hand_line():
    """With the Jacobian the identity, K_x is read off directly: the axis is its stiff
    eigenvector, at the along-axis value, and the others have the across value."""
    jacp = np.zeros((1, 3, N_JOINTS))
    jacp[0, :, :3] = np.eye(3)
    jacr = np.zeros((1, 3, N_JOINTS))
    jacr[0, :, 3:6] = np.eye(3)
    axis = np.array([[0.6, 0.0, 0.8]])
    k, b = hand_matrices(jacp, jacr, axis, np.array([[300.0, 150.0, 2.5, 1.0]]), np.ones((1, 3)))
    values, vectors = np.linalg.eigh(k[0, :3, :3])
    np.testing.assert_allclose(values, [150, 150, 300])
    assert abs(vectors[:, -1] @ axis[0]) == pytest.approx(1.0)
    np.testing.assert_allclose(np.diag(k[0])[3:6], 2.5)
    assert k[0, 6, 6] == pytest.approx(1.0)  # the one joint no handle motion uses: null
    np.testing.assert_allclose(np.diag(b[0]), 1.0)


def test_stiffening_rises_under_a_persistent_push_and_relaxes_after():
    stiffening = Stiffening(np.array([2.0]), np.array([0.3]), np.array([0.2]))
    dt = 0.01
    for _ in range(30):  # 0.3 s, one time constant
        stiffening.update(np.array([0.5]), dt)
    assert stiffening.gain[0] == pytest.approx(1 + (1 - np.exp(-1)), abs=0.03)
    for _ in range(200):
        stiffening.update(np.array([0.5]), dt)
    assert stiffening.gain[0] == pytest.approx(2.0, abs=1e-3)
    for _ in range(300):  # 3 s, ten time constants
        stiffening.update(np.array([0.0]), dt)
    assert stiffening.gain[0] == pytest.approx(1.0, abs=1e-3)


def test_a_blocked_hand_stiffens(platform):
    """Held back along its way, the hand co-contracts (up to 2x); moving freely it does not."""

    def gain_after(blocked: bool) -> float:
        op, hands, q = _hand_on(platform, EXPERT)
        for tick in range(1500):  # 3 s, ten time constants
            t = 0.002 * tick
            op.observe(t, {"thing": np.array([0.45, 0.40, 0.80])})
            torque = hands.torque(t, q[None], np.zeros((1, 7)))
            if not blocked:
                q = q + np.linalg.solve(hands.gain[0] * hands.impedance.K[0], torque[0])
        return float(hands.gain[0])

    assert gain_after(blocked=False) < 1.1
    blocked = gain_after(blocked=True)
    assert blocked > 1.5  # it stiffened
    assert blocked == pytest.approx(EXPERT.stiffening_max, abs=0.1)  # and by up to 2x


def test_a_hand_braces_where_it_expects_to_push(platform):
    """Pressing or turning something it expects to meet, the hand co-contracts ahead of
    any disturbance, to ``contact_stiffening``; elsewhere it stays relaxed."""

    def gain_after(expect_contact: bool) -> float:
        target = lambda seen: seen["thing"]  # noqa: E731
        script = [Waypoint(target, 0.0, expect_contact=expect_contact)]
        op, hands, q = _hand_on(platform, EXPERT, script)
        for tick in range(1000):
            t = 0.002 * tick
            op.observe(t, {"thing": np.array([0.45, 0.40, 0.80])})
            torque = hands.torque(t, q[None], np.zeros((1, 7)))
            q = q + np.linalg.solve(hands.gain[0] * hands.impedance.K[0], torque[0])
        return float(hands.gain[0])

    assert gain_after(expect_contact=False) < 1.1
    assert gain_after(expect_contact=True) == pytest.approx(EXPERT.contact_stiffening, abs=0.05)


def _hand_on(platform, params, script=None):
    kin = ArmKinematics()
    _, rot = kin.fk(XARM7_HOME)
    coupling = platform.couplings["left"]
    target = lambda seen: seen["thing"]  # noqa: E731
    script = script if script is not None else [Waypoint(target, 0.0)]
    base = np.array([0.0, 0.35, 0.75])
    op = ArmOperator(params, script, coupling, kin, base, rot, np.random.default_rng(0))
    hands = Hands([op], HandImpedance.on_leaders(platform, [params], ["left"]))
    return op, hands, coupling.to_leader(XARM7_HOME).copy()


def test_the_hand_does_not_brake_its_own_reach(platform):
    """The damping resists a deviation from the planned motion, not the motion: a leader
    that follows the intention at its planned rate meets no torque from the hand, and
    one held still while the plan moves is pulled along it."""
    op, hands, q = _hand_on(platform, replace(EXPERT, tremor=0.0))
    hands.start(q[None])
    moving = 0
    for tick in range(400):  # 0.8 s: the reach starts after the reaction delay
        t = 0.002 * tick
        op.observe(t, {"thing": np.array([0.45, 0.40, 0.80])})
        q_int = hands.intention(t).copy()
        rate = hands.planned_velocity.copy()
        following = hands.torque(t, q_int, rate)
        assert np.abs(following).max() < 1e-12
        if np.abs(rate).max() > 0.05:
            moving += 1
            still = hands.torque(t, q_int, np.zeros_like(rate)).copy()
            assert still[0] @ rate[0] > 0  # pulled along the plan, not braked
    assert moving > 50  # the plan did move


@pytest.mark.parametrize("cue_yield", [0.0, 2.0])
def test_a_hand_yields_to_a_felt_cue_only_when_told(platform, cue_yield):
    """A hand held still and displaced across nothing it plans takes the displacement as
    its intent at ``cue_yield`` per second, and not at all by default."""
    params = replace(EXPERT, cue_yield=cue_yield, tremor=0.0)
    op, hands, q = _hand_on(platform, params, script=[])
    shift = np.zeros(N_JOINTS)
    shift[6] = 0.2  # rad on the last wrist joint, pushed there by the leader
    hands.torque(0.0, q[None], np.zeros((1, 7)))  # it takes hold here
    for tick in range(1, 251):  # 0.5 s
        hands.torque(0.002 * tick, (q + shift)[None], np.zeros((1, 7)))
    adopted = float((op.q_int - q)[6])
    if cue_yield == 0:
        assert adopted == 0.0
    else:
        assert 0.3 * 0.2 < adopted < 0.2  # most of 0.2 rad, at 2/s for 0.5 s


def test_the_hands_weight_is_the_persons(platform):
    """A hand on a gravity-compensated leader adds inertia, not weight: the leader with
    nothing else on it stays where it is."""
    platform, session = make_sim_session("gello")
    platform.set_hand_mass(0.3)
    start = platform.leader_data.qpos.copy()
    session.run(1.0)
    assert np.abs(platform.leader_data.qpos - start).max() < 1e-3
    assert platform.leader_model.body_mass[platform.hand_bodies].tolist() == [0.3, 0.3]
    assert platform.gravity_model.body_mass[platform.hand_bodies].tolist() == [0.0, 0.0]
