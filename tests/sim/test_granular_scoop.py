"""The scooping tasks: a realistic spoon, dish, cup and grain; verdicts on constructed
states; and spills that come from physics, not from a draw."""

import dataclasses

import mujoco
import numpy as np
import pytest

from conftest import task_world
from teleguide.sim.tasks import TASKS, get_task
from teleguide.sim.tasks import granular_parts as parts
from teleguide.sim.tasks.base import set_free_pose
from teleguide.sim.tasks.granular_scoop import SETTLE, SPILL_SHARE, GranularScoop, _pitch

SCOOPS = sorted(name for name, cls in TASKS.items() if issubclass(cls, GranularScoop))


def test_the_scoops_are_registered_in_group_2():
    assert "soybean_scoop" in SCOOPS
    assert all(TASKS[name].group == 2 for name in SCOOPS)


def _place_grains(model, data, task, positions) -> None:
    """Put the first grains at ``positions`` (world), at rest."""
    for k, pos in enumerate(positions):
        set_free_pose(model, data, f"grain{k}", pos)
    mujoco.mj_forward(model, data)


@pytest.mark.parametrize("name", SCOOPS)
def test_spoon_dish_cup_and_grain_have_stated_sizes_and_masses(name):
    task, model, data = task_world(name, 0)
    spoon = model.body("spoon").id
    assert 0.035 <= model.body_subtreemass[spoon] <= 0.060  # a serving spoon
    # The spoon's bowl is concave: rims stand 8 mm over its base.
    base_top = data.geom("spoon_base").xpos[2] + parts.BASE[2]
    for rim in ("spoon_side0", "spoon_side1", "spoon_back"):
        top = data.geom(rim).xpos[2] + model.geom(rim).size[2]
        assert top - base_top == pytest.approx(parts.SIDE_H, abs=1e-4)
    assert 0.28 <= model.body_subtreemass[model.body("bowl").id] <= 0.32
    assert 0.18 <= model.body_subtreemass[model.body("cup").id] <= 0.26
    granule = task.granule
    grain = model.body("grain0").id
    assert model.body_mass[grain] == pytest.approx(granule.mass)
    assert sum(model.body(f"grain{k}").id > 0 for k in range(granule.count)) == granule.count
    if name == "soybean_scoop":
        assert 0.006 <= granule.size <= 0.008 and 0.00015 <= granule.mass <= 0.00025


def test_a_granule_out_of_range_is_refused():
    good = dataclasses.asdict(get_task("soybean_scoop").granule)
    with pytest.raises(ValueError, match="radius"):
        parts.Granule(**{**good, "radius": 0.0})
    with pytest.raises(ValueError, match="delivered"):
        parts.Granule(**{**good, "delivered": good["count"] + 1})


@pytest.mark.parametrize("name", SCOOPS)
def test_the_spoon_lies_on_its_base_and_its_rest_with_the_neck_raised(name):
    task, model, data = task_world(name, 2)
    spoon = model.body("spoon").id
    start = data.xpos[spoon].copy()
    # Its contacts as placed (stepped, at rest it falls asleep and they are dropped).
    touching = set()
    for i in range(data.ncon):
        g1, g2 = data.contact.geom[i]
        if spoon in (model.geom_bodyid[g1], model.geom_bodyid[g2]):
            touching |= {model.geom(g1).name, model.geom(g2).name}
    assert {"spoon_base", "table", "rest_bar"} <= touching
    for _ in range(500):
        mujoco.mj_step(model, data)
    np.testing.assert_allclose(data.xpos[spoon], start, atol=5e-4)
    neck = task.objects(model, data)["spoon_neck"]
    assert neck[2] - task.scene.table_height > 0.025  # fingertips fit under it
    assert task.shares(model, data)["bowl"] == 1.0  # the pile stayed in the dish


@pytest.mark.parametrize("name", SCOOPS)
def test_features_are_a_few_aggregates_not_a_pose_per_grain(name):
    task, model, data = task_world(name, 1)
    names, values = task.feature_names(), task.features(model, data)
    assert len(names) == len(values) < 40
    shares = [values[names.index(f"grain.in_{k}")] for k in ("bowl", "spoon", "cup", "table")]
    assert shares[0] == 1.0 and sum(shares) <= 1.0 + 1e-9


def test_grain_in_the_cup_is_a_success_once_it_has_settled():
    task, model, data = task_world("soybean_scoop", 3)
    cup = data.site("cup_c").xpos.copy()
    n = task.granule.delivered
    spots = [
        cup + np.array([0.012 * (k % 4) - 0.018, 0.012 * (k // 4) - 0.01, 0.01]) for k in range(n)
    ]
    _place_grains(model, data, task, spots)
    assert not task.evaluate(model, data).success  # not yet held for SETTLE
    while data.time < SETTLE + 0.1:
        mujoco.mj_step(model, data)
    state = task.evaluate(model, data)
    assert state.success and state.failure is None
    assert task.shares(model, data)["cup"] == pytest.approx(n / task.granule.count)


def test_grain_on_the_table_past_the_share_is_a_spill_and_a_little_is_not():
    task, model, data = task_world("soybean_scoop", 4)
    count = task.granule.count
    few = int(SPILL_SHARE * count)  # at the share: not yet a spill
    table = task.scene.table_height + task.granule.radius
    spots = [[0.25, 0.20 + 0.01 * k, table] for k in range(few + 1)]
    _place_grains(model, data, task, spots[:few])
    assert task.evaluate(model, data).failure is None
    _place_grains(model, data, task, spots)
    assert task.evaluate(model, data).failure == "grain_spilled"


@pytest.mark.parametrize(
    ("body", "shift", "cause"),
    [("bowl", (0.04, 0.0), "bowl_knocked"), ("cup", (0.0, 0.04), "cup_knocked")],
)
def test_a_dish_or_cup_shoved_from_its_place_is_knocked(body, shift, cause):
    task, model, data = task_world("soybean_scoop", 5)
    adr = model.jnt_qposadr[model.body(body).jntadr[0]]
    data.qpos[adr : adr + 2] += shift
    mujoco.mj_forward(model, data)
    assert task.evaluate(model, data).failure == cause


def test_a_tipped_cup_and_a_dropped_spoon_are_failures():
    task, model, data = task_world("soybean_scoop", 6)
    adr = model.jnt_qposadr[model.body("cup").jntadr[0]]
    data.qpos[adr + 3 : adr + 7] = [np.cos(0.25), np.sin(0.25), 0, 0]  # 0.5 rad over
    mujoco.mj_forward(model, data)
    assert task.evaluate(model, data).failure == "cup_tipped"
    task, model, data = task_world("soybean_scoop", 6)
    spoon = model.jnt_qposadr[model.body("spoon").jntadr[0]]
    data.qpos[spoon + 2] += 0.06  # lifted (by no hand)
    mujoco.mj_forward(model, data)
    assert task.evaluate(model, data).failure is None
    data.qpos[spoon + 2] -= 0.055  # and down again, no hand on it
    mujoco.mj_forward(model, data)
    assert task.evaluate(model, data).failure == "spoon_dropped"


def _spoon_in_the_air(granule: parts.Granule, pitch: float, grains: int) -> int:
    """A spoon moved by hand (mocap) 10 cm over a table, turned to ``pitch``, with
    ``grains`` grains laid on its base; how many are still on it after 1 s."""
    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    parts.scene_options(spec)
    spec.worldbody.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1, 1, 0.01])
    parts.add_spoon(spec, [0, 0, 0.1])
    parts.add_grains(spec, dataclasses.replace(granule, count=grains, delivered=1), [0, 0, 0])
    spoon = spec.body("spoon")
    spec.delete(spoon.first_joint())
    spoon.mocap = True
    model = spec.compile()
    data = mujoco.MjData(model)
    for k in range(grains):  # a row along the base, just over it
        x = (k - (grains - 1) / 2) * granule.size * 1.1
        set_free_pose(model, data, f"grain{k}", [x, 0, 0.1 + 2 * parts.BASE[2] + granule.radius])
    for _ in range(250):  # settle on the level spoon
        mujoco.mj_step(model, data)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, _pitch(pitch).ravel())
    data.mocap_quat[0] = quat
    for _ in range(500):
        mujoco.mj_step(model, data)
    ids = [model.body(f"grain{k}").id for k in range(grains)]
    return int((data.xpos[ids, 2] > 0.05).sum())


def test_a_spoon_tipped_nose_down_spills_over_its_open_front_and_nose_up_does_not():
    """Why the carry is nose up, and a carry tilted the other way spills: physics."""
    granule = get_task("soybean_scoop").granule
    assert _spoon_in_the_air(granule, -0.25, 4) == 4  # against the back rim
    assert _spoon_in_the_air(granule, 0.4, 4) == 0  # out over the front edge
