"""The final-approach geometry: offsets read from features, and the window it covers."""

import numpy as np
import pytest

from teleguide.data.schema import state_names
from teleguide.diagnostics.approach import (
    follower_joints,
    goal_error,
    joints_for,
    lateral_jacobians,
    lateral_velocity,
)
from teleguide.diagnostics.oracle import joint_velocities, relative_velocity
from teleguide.robot.arm import XARM7_HOME
from teleguide.robot.kinematics import ArmKinematics
from teleguide.sim.scene import SceneConfig
from teleguide.sim.tasks import get_task
from teleguide.sim.tasks.peg_insert import SOCKET_H

TABLE = SceneConfig().table_height


def _peg_features(peg_offset) -> tuple[np.ndarray, list[str]]:
    names = get_task("peg_insert").feature_names()
    values = dict.fromkeys(names, 0.0)
    socket = np.array([0.45, 0.0, TABLE + 0.16 - SOCKET_H])
    for axis, v in zip("xyz", socket, strict=True):
        values[f"socket.{axis}"] = v
    peg = socket + np.array([0.0, 0.0, SOCKET_H]) + np.asarray(peg_offset)
    for axis, v in zip("xyz", peg, strict=True):
        values[f"peg.{axis}"] = v
    values["socket.qw"] = values["peg.qw"] = 1.0
    return np.array([values[n] for n in names]), names


def test_peg_offset_is_the_hole_minus_the_peg_inside_the_window():
    err = goal_error("peg_insert", *_peg_features([0.005, -0.002, 0.03]))
    np.testing.assert_allclose(err, [-0.005, 0.002, -0.03], atol=1e-9)


@pytest.mark.parametrize("offset", [[0.0, 0.0, 0.10], [0.06, 0.0, 0.03], [0.0, 0.0, -0.01]])
def test_outside_the_final_approach_there_is_no_offset(offset):
    assert goal_error("peg_insert", *_peg_features(offset)) is None


def _pen_features(pen_offset) -> tuple[np.ndarray, list[str]]:
    names = get_task("pen_uncap").feature_names()
    values = dict.fromkeys(names, 0.0)
    target = np.array([0.56, -0.06, TABLE + 0.0005])
    for axis, v, u in zip("xyz", target, target + np.asarray(pen_offset), strict=True):
        values[f"pen_target.{axis}"], values[f"pen.{axis}"] = v, u
    values["pen.qw"] = 1.0
    return np.array([values[n] for n in names]), names


def test_the_pen_is_approaching_its_mark_within_a_wider_reach():
    """The mark takes a pen within 6 cm of its centre: one lowered 6.5 cm off is still
    approaching it (the peg's 4 cm reach would miss the pens set down just beside it)."""
    err = goal_error("pen_uncap", *_pen_features([0.065, 0.0, 0.03]))
    np.testing.assert_allclose(err, [-0.065, 0.0, -0.03], atol=1e-9)
    assert goal_error("pen_uncap", *_pen_features([0.0, 0.0, 0.12])) is None  # still high
    assert goal_error("pen_uncap", *_pen_features([0.25, 0.2, 0.03])) is None  # at the holder


def test_only_tasks_with_a_goal_geometry():
    with pytest.raises(KeyError, match="unknown task with goal geometry 'box_open'"):
        goal_error("box_open", np.zeros(14), [])


def test_the_socket_hand_moves_the_goal_the_other_way():
    kin = ArmKinematics(SceneConfig().follower)
    q = np.zeros(7)
    moving = lateral_jacobians("peg_insert", kin, {"left": q, "right": q})
    assert [(sign, side) for sign, _, side in moving] == [(1, "right"), (-1, "left")]
    assert all(jacobian.shape == (2, 7) for _, jacobian, _ in moving)


@pytest.mark.parametrize("task", ["peg_insert", "cup_handover", "pen_uncap"])
def test_joint_velocities_for_a_lateral_motion_give_that_motion_back(task):
    kin = ArmKinematics(SceneConfig().follower)
    q = np.asarray(XARM7_HOME, dtype=float)
    moving = lateral_jacobians(task, kin, {"left": q, "right": q + 0.05})
    wanted = np.array([0.012, -0.007])
    joints = joints_for(moving, wanted)
    assert set(joints) == {side for _, _, side in moving}
    np.testing.assert_allclose(lateral_velocity(moving, joints), wanted, atol=1e-9)
    # Only one arm's share: half the motion when two arms carry it.
    first = moving[0][2]
    one = {side: (v if side == first else np.zeros(7)) for side, v in joints.items()}
    np.testing.assert_allclose(lateral_velocity(moving, one), wanted / len(moving), atol=1e-9)


def test_follower_joints_are_read_by_name():
    names = state_names()
    state = np.arange(len(names), dtype=float)
    joints = follower_joints(state)
    assert names[int(joints["right"][0])] == "right_joint1.pos"
    assert names[int(joints["left"][6])] == "left_joint7.pos"


@pytest.mark.parametrize("task", ["peg_insert", "cup_handover"])
def test_the_oracles_joint_motion_gives_its_velocity_the_least_way_by_default(task):
    kin = ArmKinematics(SceneConfig().follower)
    q = np.asarray(XARM7_HOME, dtype=float)
    joints = {"left": q, "right": q + 0.05}
    v = np.array([0.01, -0.02, 0.005])
    least = joint_velocities(task, kin, joints, v)
    kept = joint_velocities(task, kin, joints, v, keep_orientation=True)
    for mapped in (least, kept):
        np.testing.assert_allclose(relative_velocity(task, kin, joints, mapped), v, atol=1e-9)
    assert sum(np.linalg.norm(d) for d in least.values()) < sum(
        np.linalg.norm(d) for d in kept.values()
    )
