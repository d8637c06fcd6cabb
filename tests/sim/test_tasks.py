"""Tasks: registry, clean physics, experts succeed, and failures come from physics."""

from dataclasses import replace

import mujoco
import numpy as np
import pytest

from conftest import assert_finite_state, task_world, warnings_raised
from teleguide.sim.rollout import run_episode
from teleguide.sim.scene import build_follower_scene
from teleguide.sim.tasks import TASKS, get_task, list_tasks

TASK_NAMES = sorted(TASKS)


def _world(name, seed):
    """A task's compiled scene at home, objects placed by ``seed``."""
    return task_world(name, seed)


def test_registry_lists_the_tasks_with_descriptions():
    listed = list_tasks()
    expected = {
        "cup_handover",
        "pen_uncap",
        "box_open",
        "peg_insert",
        "spoon_grasp",
        "bowl_open",
        "water_pour",
        "soybean_scoop",
    }
    assert set(listed) >= expected
    assert all(len(text) > 20 for text in listed.values())
    with pytest.raises(KeyError, match="unknown task"):
        get_task("juggling")


@pytest.mark.parametrize("name", TASK_NAMES)
def test_task_scene_steps_under_random_controls_without_warnings(name):
    _, model, data = _world(name, seed=0)
    rng = np.random.default_rng(1)
    lo, hi = model.actuator_ctrlrange.T
    for i in range(500):
        if i % 50 == 0:
            data.ctrl[:] = rng.uniform(lo, hi) * 0.3
        mujoco.mj_step(model, data)
    assert warnings_raised(data) == {}
    assert_finite_state(data)


@pytest.mark.parametrize("name", TASK_NAMES)
def test_objects_rest_still_on_the_table(name):
    """Nothing in a task moves on its own: a failure must have a cause."""
    task, model, data = _world(name, seed=3)
    mujoco.mj_forward(model, data)
    before = task.features(model, data)
    for _ in range(1000):
        mujoco.mj_step(model, data)
    np.testing.assert_allclose(task.features(model, data), before, atol=2e-3)
    state = task.evaluate(model, data)
    assert state.failure is None and not state.success


@pytest.mark.parametrize("name", TASK_NAMES)
def test_features_are_named_and_show_where_the_goal_is(name):
    """Every feature has a name; a randomised goal mark is in them, where it was put."""
    task, model, data = _world(name, seed=5)
    mujoco.mj_forward(model, data)
    values, names = task.features(model, data), task.feature_names()
    assert len(values) == len(names) == len(set(names))
    for site in task.goal_sites:
        at = [names.index(f"{site}.{axis}") for axis in "xyz"]
        np.testing.assert_allclose(values[at], data.site(site).xpos)
    if name == "cup_handover":
        moved = _world(name, seed=6)
        mujoco.mj_forward(moved[1], moved[2])
        changed = moved[0].features(moved[1], moved[2]) != values
        assert changed[[names.index("target.x"), names.index("target.y")]].all()


@pytest.mark.parametrize("name", TASK_NAMES)
def test_an_expert_with_force_feedback_completes_the_task(name):
    episode = run_episode(name, "factr", "expert", seed=7)
    assert episode.outcome.success, episode.outcome
    assert episode.outcome.time < get_task(name).time_limit


def test_a_misjudged_depth_fails_the_grasp_for_physical_reasons(monkeypatch):
    """The same expert, told the peg is 3 cm nearer than it is, knocks or misses it."""
    import teleguide.sim.rollout as rollout
    from teleguide.sim import operator

    base = rollout.sample_operator

    def misjudging(skill, seed):
        return replace(base(skill, seed), bias_std=0.0, depth_bias_std=0.0)

    monkeypatch.setattr(rollout, "sample_operator", misjudging)
    ok = run_episode("peg_insert", "factr", "expert", seed=3)
    assert ok.outcome.success, ok.outcome
    original_init = operator.ArmOperator.__init__

    def biased_init(self, *args, **kwargs):
        original_init(self, *args, **kwargs)
        self.bias = np.array([-0.03, 0.0, 0.0])

    monkeypatch.setattr(operator.ArmOperator, "__init__", biased_init)
    bad = run_episode("peg_insert", "factr", "expert", seed=3)
    assert not bad.outcome.success
    assert bad.outcome.cause not in ("success", "timeout")


@pytest.mark.parametrize("name", TASK_NAMES)
def test_the_whole_platform_steps_under_random_leader_torques(name):
    """In the style of MuJoCo Menagerie's model tests: both worlds, the followers slaved
    to leaders pushed about by random hand torques for 3 s, stay free of warnings and
    NaN, and no object leaves the world (a body below the floor or far off)."""
    from teleguide.sim.backend import PlatformConfig, SimPlatform, make_sim_session

    task = get_task(name)
    follower = build_follower_scene(task.scene, add_objects=task.add_objects)
    platform = SimPlatform(PlatformConfig(scene=task.scene), follower_scene=follower)
    task.randomize(platform.model, platform.data, np.random.default_rng(2))
    mujoco.mj_forward(platform.model, platform.data)
    _, session = make_sim_session("factr", platform=platform)
    leaders = session.teleop
    rng = np.random.default_rng(3)
    torques = np.zeros((2, 7))
    for tick in range(1500):  # 3 s at the 2 ms servo period
        if tick % 50 == 0:  # a new push every 0.1 s, up to 3 Nm a joint
            torques = rng.uniform(-3.0, 3.0, torques.shape)
            leaders.set_hand_torques(torques, rng.uniform(-1.0, 1.0, 2))
        session.tick()
    for data in (platform.data, platform.leader_data):
        assert warnings_raised(data) == {}
        assert_finite_state(data)
    # Every body, not only the tracked ones: particles, grains and rests too.
    for body in range(1, platform.model.nbody):
        x, y, z = platform.data.xpos[body]
        name = platform.model.body(body).name
        assert abs(x) < 2.0 and abs(y) < 2.0 and -0.05 < z < 2.0, (name, x, y, z)
