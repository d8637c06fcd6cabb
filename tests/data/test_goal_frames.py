"""Goal-frame features: a part's pose in its goal's frame, computed from world poses, the
same in the simulation's recorded features as by hand."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from teleguide.data.goal_frames import (
    GoalFrame,
    goal_frame_features,
    goal_frame_names,
    quat_matrix,
    quat_multiply,
)
from teleguide.errors import DatasetError
from teleguide.sim.rollout import _platform
from teleguide.sim.scene import SceneConfig
from teleguide.sim.tasks import get_task

NAMES = [*(f"part.{a}" for a in "xyz"), *(f"part.q{a}" for a in "wxyz")]
NAMES += [*(f"goal.{a}" for a in "xyz"), *(f"goal.q{a}" for a in "wxyz"), "mark.x", "mark.y"]
NAMES += ["mark.z"]


def _yaw(angle: float) -> np.ndarray:
    return np.array([np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)])


def _features(part, part_q, goal, goal_q, mark) -> np.ndarray:
    return np.concatenate([part, part_q, goal, goal_q, mark])


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.0])
def test_a_part_is_read_in_its_goals_rotated_frame(yaw):
    goal_q = _yaw(yaw)
    local = np.array([0.03, -0.01, 0.02])
    goal = np.array([0.4, 0.1, 0.8])
    part = goal + quat_matrix(goal_q) @ (local + np.array([0, 0, 0.05]))
    part_q = quat_multiply(goal_q, _yaw(0.2))
    frames = [GoalFrame("part", "goal", (0.0, 0.0, 0.05)), GoalFrame("part", "mark")]
    x = _features(part, part_q, goal, goal_q, np.array([0.4, 0.0, 0.75]))
    out = goal_frame_features(x, NAMES, frames)
    names = goal_frame_names(frames, NAMES)
    assert len(out) == len(names) == 3 + 4 + 3
    np.testing.assert_allclose(out[:3], local, atol=1e-12)
    np.testing.assert_allclose(out[3:7], _yaw(0.2), atol=1e-12)  # the part's own turn
    np.testing.assert_allclose(out[7:], part - [0.4, 0.0, 0.75], atol=1e-12)  # a site: world
    assert names[0] == "part@goal.x" and names[3] == "part@goal.qw" and names[7] == "part@mark.x"


def test_the_relative_quaternion_is_one_of_the_pair_with_w_up():
    x = _features(np.zeros(3), -_yaw(0.3), np.zeros(3), _yaw(0.1), np.zeros(3))
    out = goal_frame_features(x, NAMES, [GoalFrame("part", "goal")])
    assert out[3] > 0
    np.testing.assert_allclose(out[3:7], _yaw(0.2), atol=1e-12)


def test_a_missing_world_feature_names_what_there_is():
    with pytest.raises(DatasetError, match=r"nothing\.x"):
        goal_frame_features(np.zeros(len(NAMES)), NAMES, [GoalFrame("nothing", "goal")])


def test_the_peg_is_read_from_the_hole_top_as_mujoco_places_it():
    task = get_task("peg_insert")
    platform = _platform(task, SceneConfig())
    platform.reset()
    task.randomize(platform.model, platform.data, np.random.default_rng(3))
    mujoco.mj_forward(platform.model, platform.data)
    names = task.feature_names()
    features = task.features(platform.model, platform.data)
    at = [names.index(f"peg@socket.{a}") for a in "xyz"]
    d = platform.data
    socket = d.body("socket")
    expected = socket.xmat.reshape(3, 3).T @ (d.body("peg").xpos - d.site("hole_top").xpos)
    np.testing.assert_allclose(features[at], expected, atol=1e-9)
    assert len(features) == len(names)
