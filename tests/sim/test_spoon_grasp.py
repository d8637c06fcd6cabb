"""spoon_grasp: a realistic spoon, resting as a spoon does, and failures from physics."""

import mujoco
import numpy as np

from conftest import task_world
from teleguide.sim.rollout import run_episode
from teleguide.sim.tasks.spoon_grasp import STEEL_ON_TABLE


def _world(seed: int = 0):
    return task_world("spoon_grasp", seed)


def test_the_spoon_has_a_tablespoons_size_mass_and_steel_friction():
    _, model, data = _world()
    spoon = model.body("spoon").id
    assert 0.025 <= model.body_subtreemass[spoon] <= 0.040
    # Length along the spoon's axis: the bowl's tip to the handle's tip.
    geoms = range(model.body_geomadr[spoon], model.body_geomadr[spoon] + model.body_geomnum[spoon])
    axis = data.xmat[spoon].reshape(3, 3)[:, 0]
    ends = []
    for g in geoms:
        half = model.geom_size[g][0]
        centre = data.geom_xpos[g] @ axis
        ends += [centre - half, centre + half]
    assert 0.16 <= max(ends) - min(ends) <= 0.19
    table = model.geom("table").id
    pairs = [
        model.pair_friction[i][0]
        for i in range(model.npair)
        if table in (model.pair_geom1[i], model.pair_geom2[i])
    ]
    assert pairs and all(mu == STEEL_ON_TABLE for mu in pairs)
    assert 0.2 <= STEEL_ON_TABLE <= 0.4


def test_it_rests_on_its_bowl_and_handle_tip_with_the_neck_raised():
    task, model, data = _world(seed=2)
    for _ in range(500):
        mujoco.mj_step(model, data)
    touching = {
        model.geom(g).name
        for i in range(data.ncon)
        for g in data.contact.geom[i]
        if model.geom_bodyid[g] == model.body("spoon").id
    }
    assert touching == {"spoon_bowl", "spoon_handle"}
    neck = task.objects(model, data)["spoon_neck"]
    assert neck[2] - task.scene.table_height > 0.008  # room under it for the fingertips


def test_a_spoon_turned_over_on_the_table_is_a_failure():
    task, model, data = _world()
    adr = model.jnt_qposadr[model.body("spoon").jntadr[0]]
    data.qpos[adr + 2] += 0.02
    data.qpos[adr + 3 : adr + 7] = [0.0, 1.0, 0.0, 0.0]  # upside down
    mujoco.mj_forward(model, data)
    assert task.evaluate(model, data).failure == "spoon_flipped"


def test_a_pinch_misjudged_high_closes_over_the_strip_and_is_tried_again(monkeypatch):
    """An expert who sees the spoon 12 mm higher than it is closes its fingertips over
    the neck; the spoon stays down as the hand rises, so it looks again and pinches
    again, and takes it."""
    from teleguide.sim import operator

    original = operator.ArmOperator._draw_bias
    drawn: dict[str, int] = {}

    def high_first(self):
        bias = original(self)
        if self.side == "right" and not drawn.get("right"):
            drawn["right"] = 1
            bias = np.array([0.0, 0.0, 0.012])
        return bias

    monkeypatch.setattr(operator.ArmOperator, "_draw_bias", high_first)
    episode = run_episode("spoon_grasp", "factr", "expert", seed=7)
    assert episode.attempts == 2
    assert episode.outcome.success, episode.outcome
