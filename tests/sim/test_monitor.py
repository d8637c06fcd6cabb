"""Monitor: collision detection, lost objects, time-out, first-event time."""

import mujoco
import numpy as np
import pytest

from teleguide.sim.monitor import Monitor, SafetyLimits
from teleguide.sim.scene import SceneConfig, build_follower_scene
from teleguide.sim.tasks import get_task

ZERO = np.zeros((2, 7))  # rows: left, right


@pytest.fixture
def world():
    task = get_task("cup_handover")
    model = build_follower_scene(add_objects=task.add_objects).spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    task.randomize(model, data, np.random.default_rng(0))
    mujoco.mj_forward(model, data)
    return task, model, data


def test_a_sustained_torque_over_the_limit_is_an_estop(world):
    task, model, data = world
    monitor = Monitor(task, model, SceneConfig())
    high = np.zeros((2, 7))
    high[0, 1] = 40.0
    outcome = None
    for i in range(20):
        outcome = monitor.check_safety(0.002 * i, high, data) or outcome
    assert outcome is not None and outcome.cause == "estop_torque"
    assert "left joint2" in outcome.detail
    assert outcome.event_time == pytest.approx(outcome.time)


def test_a_one_tick_spike_is_filtered_like_a_real_torque_estimate(world):
    task, model, data = world
    monitor = Monitor(task, model, SceneConfig(), SafetyLimits(filter_s=0.01))
    monitor.check_safety(0.0, ZERO, data)
    spike = np.zeros((2, 7))
    spike[0, 1] = 40.0
    assert monitor.check_safety(0.002, spike, data) is None
    for i in range(2, 50):
        assert monitor.check_safety(0.002 * i, ZERO, data) is None


def test_an_object_on_the_floor_is_lost(world):
    task, model, data = world
    monitor = Monitor(task, model, SceneConfig())
    cup = model.body("cup").jntadr[0]
    data.qpos[model.jnt_qposadr[cup] + 2] = 0.05  # on the floor
    mujoco.mj_forward(model, data)
    outcome = monitor.check(1.0, data)
    assert outcome.cause == "object_off_table" and not outcome.success


def test_time_out_ends_the_episode(world):
    task, model, data = world
    monitor = Monitor(task, model, SceneConfig())
    assert monitor.check(task.time_limit - 1.0, data) is None
    assert monitor.check(task.time_limit, data).cause == "timeout"


def test_the_outcome_is_final(world):
    task, model, data = world
    monitor = Monitor(task, model, SceneConfig())
    first = monitor.check(task.time_limit, data)
    assert monitor.check(task.time_limit + 5.0, data) is first


def test_torques_of_the_wrong_shape_are_refused(world):
    task, model, data = world
    monitor = Monitor(task, model, SceneConfig())
    with pytest.raises(ValueError, match="expected"):
        monitor.check_safety(0.0, np.zeros(7), data)
