"""The simulated Robot/Teleoperator: features, clamping and bad input."""

import numpy as np
import pytest

from teleguide.sim.backend import MAX_HAND_TORQUE, SimPlatform


@pytest.fixture
def platform():
    return SimPlatform()


def test_observation_matches_declared_features(platform):
    robot = platform.robot()
    obs = robot.get_observation()
    assert set(obs) == set(robot.observation_features)
    for key, shape in robot.observation_features.items():
        assert obs[key].shape == shape
    assert all(k.startswith(("left_", "right_")) for k in obs)


def test_nan_velocity_command_stops_the_joint(platform):
    robot = platform.robot()
    sent = robot.send_action({"left_joint.vel": np.array([np.nan, 0.5, np.inf, 0, 0, 0, 0])})
    np.testing.assert_array_equal(sent["left_joint.vel"][[0, 2]], 0.0)
    assert sent["left_joint.vel"][1] == 0.5
    assert robot.rejected_commands == 2
    for _ in range(50):
        platform.step()
    assert np.all(np.isfinite(platform.data.qpos))


def test_velocity_commands_clamp_to_the_servo_limit(platform):
    robot = platform.robot()
    sent = robot.send_action({"right_joint.vel": np.full(7, 100.0), "right_gripper.pos": 7.0})
    assert np.all(sent["right_joint.vel"] <= np.pi + 1e-12)
    assert sent["right_gripper.pos"][0] == 1.0


def test_unknown_keys_and_wrong_shapes_are_clear_errors(platform):
    robot, teleop = platform.robot(), platform.teleoperator()
    with pytest.raises(KeyError, match=r"unknown action key 'left_joint\.pos'"):
        robot.send_action({"left_joint.pos": np.zeros(7)})
    with pytest.raises(ValueError, match="shape"):
        robot.send_action({"left_joint.vel": np.zeros(6)})
    with pytest.raises(KeyError, match="unknown feedback key"):
        teleop.send_feedback({"middle_joint.effort": np.zeros(7)})
    with pytest.raises(KeyError, match="unknown side"):
        teleop.set_hand_torque("middle", np.zeros(7))


def test_leader_torque_saturates_like_a_small_servo(platform):
    teleop = platform.teleoperator()
    teleop.send_feedback({"left_joint.effort": np.full(7, 50.0)})
    assert np.all(platform.leader_data.ctrl[platform.leader_motors["left"]] <= 1.5)
    teleop.send_feedback({"left_joint.effort": np.full(7, np.nan)})
    np.testing.assert_array_equal(platform.leader_data.ctrl[platform.leader_motors["left"]], 0.0)
    assert teleop.rejected_feedback == 7


def test_hand_torques_are_bounded_and_non_finite_entries_apply_nothing(platform):
    teleop = platform.teleoperator()
    applied = platform.leader_data.qfrc_applied
    left = platform.dadr(platform.leader_model, platform.leader_joints["left"])
    right = platform.dadr(platform.leader_model, platform.leader_joints["right"])
    torques = np.full((2, 7), 50.0)
    torques[1, 3] = np.nan
    teleop.set_hand_torques(torques, np.array([np.inf, 0.5]))
    np.testing.assert_array_equal(applied[left], MAX_HAND_TORQUE)
    assert applied[right][3] == 0.0 and applied[right][0] == MAX_HAND_TORQUE
    trigger = {s: platform.leader_model.jnt_dofadr[platform.trigger[s]] for s in ("left", "right")}
    assert applied[trigger["left"]] == 0.0 and applied[trigger["right"]] == 0.5
    # One side alone leaves the other hand where it was.
    teleop.set_hand_torque("left", np.zeros(7), 0.2)
    np.testing.assert_array_equal(applied[left], 0.0)
    assert applied[right][0] == MAX_HAND_TORQUE and applied[trigger["right"]] == 0.5
    with pytest.raises(ValueError, match="shape"):
        teleop.set_hand_torques(np.zeros(7), np.zeros(2))


def test_reset_to_a_given_pose_matches_leaders(platform):
    q = np.array([0.3, -0.1, 0.2, 1.0, 0.1, 1.0, -0.2])
    platform.reset({"left": q, "right": q})
    action = platform.teleoperator().get_action()
    np.testing.assert_allclose(action["left_joint.pos"], q)
    np.testing.assert_allclose(platform.robot().get_observation()["right_joint.pos"], q)


@pytest.mark.parametrize(
    "pose, message",
    [
        (np.full(7, 3.5), "outside the joint limits"),
        (np.zeros(6), "7 finite"),
        (np.full(7, np.nan), "7 finite"),
    ],
)
def test_reset_rejects_impossible_poses(platform, pose, message):
    with pytest.raises(ValueError, match=message):
        platform.reset({"left": pose, "right": pose})


def test_gripper_closure_reads_zero_open_and_one_closed(platform):
    robot = platform.robot()
    assert robot.get_observation()["left_gripper.pos"][0] == pytest.approx(0.0, abs=1e-6)
    for _ in range(300):
        robot.send_action({"left_gripper.pos": np.array([1.0])})
        platform.step()
    assert robot.get_observation()["left_gripper.pos"][0] > 0.95


def test_a_command_for_one_arm_leaves_the_other_arms_servos_as_sent(platform):
    robot, ctrl = platform.robot(), platform.data.ctrl
    robot.send_action({"left_joint.vel": np.full(7, 0.1), "right_joint.vel": np.full(7, 0.2)})
    sent = robot.send_action({"left_joint.vel": np.full(7, 0.3)})
    np.testing.assert_array_equal(ctrl[platform.arm_servos["left"]], 0.3)
    np.testing.assert_array_equal(ctrl[platform.arm_dampers["left"]], 0.3)
    np.testing.assert_array_equal(ctrl[platform.arm_servos["right"]], 0.2)
    np.testing.assert_array_equal(sent["right_joint.vel"], 0.2)
