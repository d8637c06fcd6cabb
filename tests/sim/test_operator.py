"""Simulated operators: seeded, skill-ordered, and able to drive the follower to a target."""

import numpy as np
import pytest

from teleguide.robot.arm import XARM7_HOME
from teleguide.robot.kinematics import ArmKinematics
from teleguide.sim.backend import make_sim_session
from teleguide.sim.hand import HandImpedance, Hands
from teleguide.sim.operator import SKILLS, ArmOperator, sample_operator
from teleguide.sim.script import Waypoint

BASE = np.array([0.0, 0.35, 0.75])  # the left arm's mount in the world
OBJECT = BASE + np.array([0.45, 0.05, 0.05])  # a point in the world, not a body


def _script():
    above = lambda seen: seen["thing"] + np.array([0, 0, 0.12])  # noqa: E731
    at = lambda seen: seen["thing"] + np.array([0, 0, 0.03])  # noqa: E731
    return [Waypoint(above, 0.0), Waypoint(at, 1.0), Waypoint(above, 1.0, dwell=0.5)]


def _run(params, seed, seconds=9.0):
    platform, session = make_sim_session("gello")
    kin = ArmKinematics()
    _, rot = kin.fk(XARM7_HOME)
    rng = np.random.default_rng(seed)
    op = ArmOperator(params, _script(), platform.couplings["left"], kin, BASE, rot, rng)
    hand = Hands([op], HandImpedance.on_leaders(platform, [params], ["left"]))
    teleop = session.teleop
    log = []

    def hook(t, leader, follower):
        op.observe(t, {"thing": OBJECT})
        q_l, dq_l = leader["left_joint.pos"], leader["left_joint.vel"]
        tau = hand.torque(t, q_l[None], dq_l[None])[0]
        teleop.set_hand_torque("left", tau, trigger_torque=0.2 * op.grip)
        log.append(follower["left_joint.pos"].copy())

    session.servo_hooks.append(hook)
    frames = session.run(seconds)
    tool = kin.fk(log[-1])[0] + BASE
    return op, tool, frames


def test_presets_order_skill():
    e, i, n = SKILLS["expert"], SKILLS["intermediate"], SKILLS["novice"]
    for name in ("bias_std", "noise_std", "tremor", "reaction_delay", "grasp_timing_std"):
        assert getattr(e, name) < getattr(i, name) < getattr(n, name), name
    assert e.speed > i.speed > n.speed


def test_sampling_is_seeded_and_stays_near_the_preset():
    a, b = sample_operator("novice", 3), sample_operator("novice", 3)
    assert a == b
    assert a != sample_operator("novice", 4)
    assert 0.8 * SKILLS["novice"].tremor <= a.tremor <= 1.2 * SKILLS["novice"].tremor
    skills = {sample_operator("mixed", s).skill for s in range(30)}
    assert skills == set(SKILLS)
    with pytest.raises(KeyError, match="unknown skill"):
        sample_operator("wizard", 0)


def test_expert_brings_the_follower_to_the_perceived_target():
    op, tool, frames = _run(SKILLS["expert"], seed=0)
    assert op.done
    goal = OBJECT + op.bias + np.array([0, 0, 0.12])
    assert np.linalg.norm(tool - goal) < 0.01
    grips = [f.command["left_gripper.pos"][0] for f in frames]
    assert max(grips) > 0.9  # the trigger was squeezed through the leader


def test_same_seed_same_trajectory():
    _, tool_a, frames_a = _run(SKILLS["intermediate"], seed=5, seconds=3.0)
    _, tool_b, frames_b = _run(SKILLS["intermediate"], seed=5, seconds=3.0)
    np.testing.assert_array_equal(tool_a, tool_b)
    qa = np.array([f.follower["left_joint.pos"] for f in frames_a])
    qb = np.array([f.follower["left_joint.pos"] for f in frames_b])
    np.testing.assert_array_equal(qa, qb)


def test_both_hands_together_act_as_each_hand_alone():
    """Stacking the hands' servo-rate part changes nothing about either hand."""
    kin = ArmKinematics()
    _, rot = kin.fk(XARM7_HOME)
    platform = make_sim_session("gello")[0]
    coupling = platform.couplings["left"]
    params = [sample_operator("novice", 1), sample_operator("expert", 2)]

    def arm(i):
        rng = np.random.default_rng(10 + i)
        return ArmOperator(params[i], _script(), coupling, kin, BASE, rot, rng, {}, f"arm{i}")

    def on(i: list[int]) -> HandImpedance:
        sides = [("left", "right")[k] for k in i]
        return HandImpedance.on_leaders(platform, [params[k] for k in i], sides)

    pair = Hands([arm(0), arm(1)], on([0, 1]))
    alone = [Hands([arm(0)], on([0])), Hands([arm(1)], on([1]))]
    q0 = coupling.to_leader(XARM7_HOME)
    rng = np.random.default_rng(0)
    for tick in range(300):
        t = 0.002 * tick
        q, dq = q0 + 0.01 * rng.standard_normal((2, 7)), rng.standard_normal((2, 7))
        for hand in (pair, *alone):
            for a in hand.arms:
                a.observe(t, {"thing": OBJECT})
        both = pair.torque(t, q, dq).copy()
        for i, hand in enumerate(alone):
            np.testing.assert_array_equal(both[i], hand.torque(t, q[i : i + 1], dq[i : i + 1])[0])
    assert np.abs(both).max() > 0


def test_novices_misjudge_more_than_experts():
    def bias(skill):
        return np.mean([np.linalg.norm(_bias(skill, s)) for s in range(40)])

    assert bias("novice") > 2 * bias("expert")


def _bias(skill, seed):
    rng = np.random.default_rng(seed)
    op = ArmOperator(sample_operator(skill, seed), _script(), None, None, BASE, np.eye(3), rng)
    return op.bias


def _progress_under(push, seconds=0.8):
    """Segment progress of an expert hand whose leader is held where the hand's spring
    pushes on it with ``push(travel)`` (Nm), as something in its way would."""
    kin = ArmKinematics()
    _, rot = kin.fk(XARM7_HOME)
    platform = make_sim_session("gello")[0]
    coupling = platform.couplings["left"]
    op = ArmOperator(
        SKILLS["expert"], _script(), coupling, kin, BASE, rot, np.random.default_rng(0)
    )
    hand = Hands([op], HandImpedance.on_leaders(platform, [SKILLS["expert"]], ["left"]))
    q = coupling.to_leader(XARM7_HOME)[None].copy()
    for tick in range(int(seconds / 0.002)):
        t = 0.002 * tick
        op.observe(t, {"thing": OBJECT})
        torque = hand.torque(t, q, np.zeros((1, 7)))[0]  # c K_q (q_int - q) at rest
        stiffness = hand.gain[0] * hand.impedance.K[0]
        intended = q[0] + np.linalg.solve(stiffness, torque)
        if op.index >= 0:
            q = (intended - np.linalg.solve(stiffness, push(op.travel)))[None]
    assert op.index == 0  # still on the first segment: the progress below compares
    return op._tau


@pytest.mark.parametrize("direction", ["along", "across"])
def test_only_a_push_against_the_hands_travel_holds_it_back(direction):
    """Resistance is what blocks the hand: a leader held back along the hand's path stops
    it pressing on; one pulled along or pushed across the path does not."""
    force = 0.6  # Nm on the joint that travels most

    def ahead(travel):
        return force * travel / np.abs(travel).max()

    free = _progress_under(lambda travel: np.zeros(7))
    blocked = _progress_under(ahead)  # the hand pushes ahead: its leader is held back

    def moved(travel):
        if direction == "along":
            return -ahead(travel)  # the leader is pulled ahead of the hand
        side = np.roll(travel, 1) - travel * (np.roll(travel, 1) @ travel)
        return force * side / np.abs(side).max()

    assert blocked < 0.5 * free
    assert _progress_under(moved) == pytest.approx(free, rel=0.05)
