"""water_pour: realistic glasses and water, a settled rest state, predicates on built
states, and spills and knocks that come from physics, not from a draw."""

import mujoco
import numpy as np
import pytest

from conftest import task_world
from teleguide.sim.tasks.base import set_free_pose
from teleguide.sim.tasks.water import CupShape
from teleguide.sim.tasks.water_pour import (
    DROP_MASS,
    DROP_R,
    N_DROPS,
    SOURCE,
    TARGET,
    _inside,
)


def _world(seed: int = 0):
    return task_world("water_pour", seed)


def _drops(model) -> list[int]:
    return [model.body(f"drop{k}").id for k in range(N_DROPS)]


def _place_drops(model, data, positions) -> None:
    """Put the particles at world ``positions`` (slide joints measure from the spec)."""
    for body, pos in zip(_drops(model), positions, strict=True):
        adr = model.jnt_qposadr[model.body_jntadr[body]]
        data.qpos[adr : adr + 3] = np.asarray(pos) - model.body_pos[body]
    mujoco.mj_forward(model, data)


def _shoved_source(model, data, steps: int = 1500):
    """Step the world with a sideways shove at the source's rim for the first 80 ms, as a
    hand sweeping into it would give; yields each step's index once it is taken."""
    source = model.body("source").id
    rim = np.array([0.0, 0.0, SOURCE.height])
    for i in range(steps):
        data.qfrc_applied[:] = 0.0
        if i < 40:
            mujoco.mj_applyFT(
                model, data, np.array([0.0, 8.0, 0.0]), np.zeros(3),
                data.xpos[source] + rim, source, data.qfrc_applied,
            )  # fmt: skip
        mujoco.mj_step(model, data)
        yield i


def test_the_glasses_and_the_water_have_realistic_sizes_and_masses():
    _, model, _ = _world()
    assert 0.19e-3 <= SOURCE.capacity <= 0.26e-3  # m^3: a 200 ml cup, brimful 244 ml
    assert 2 * SOURCE.radius == pytest.approx(0.08)
    assert 0.15 <= model.body_subtreemass[model.body("source").id] <= 0.25
    assert 0.10 <= model.body_subtreemass[model.body("target").id] <= 0.25
    water = sum(model.body_mass[b] for b in _drops(model))
    assert water == pytest.approx(0.100)  # 100 ml of water
    assert pytest.approx(0.100) == N_DROPS * DROP_MASS
    assert 20 <= N_DROPS <= 60  # dozens, not hundreds
    # Frictionless and cheap: one row per contact, whatever they touch.
    geom = model.geom("drop0_geom")
    assert geom.condim[0] == 1 and geom.priority[0] > model.geom("source_floor").priority[0]
    with pytest.raises(ValueError, match="wall"):
        CupShape(radius=0.04, height=0.065, wall=0.05, floor=0.005, mass=0.2)


def test_the_water_rests_settled_in_the_source_at_about_100_ml():
    task, model, data = _world(seed=4)
    shares = task.water(model, data)
    assert shares == {"in_source": 1.0, "in_target": 0.0, "spilled": 0.0}
    drops = data.xpos[_drops(model)]
    local_z = drops[:, 2] - data.xpos[model.body("source").id][2]
    # The heap's top, as a level of water: 90-115 ml in this glass.
    level = np.sort(local_z)[-N_DROPS // 5 :].mean() + DROP_R - SOURCE.floor
    volume = np.pi * SOURCE.inner_radius**2 * level
    assert 0.9e-4 <= volume <= 1.15e-4
    dofs = [model.jnt_dofadr[model.body_jntadr[b]] + i for b in _drops(model) for i in range(3)]
    for _ in range(500):
        mujoco.mj_step(model, data)
    assert np.abs(data.qvel[dofs]).max() < 0.01  # at rest, not creeping


def test_a_particle_knows_whether_it_is_in_a_glass():
    _, model, data = _world()
    source = model.body("source").id
    base = data.xpos[source]
    inner = SOURCE.inner_radius
    points = base + np.array(
        [
            [0, 0, SOURCE.floor + DROP_R],  # on the floor: in
            [0.9 * inner, 0, 0.03],  # by the wall: in
            [inner + 0.005, 0, 0.03],  # in the wall's thickness: out
            [0, 0, SOURCE.height + 2 * DROP_R],  # above the rim: out
            [0, 0, -0.005],  # under the floor: out
        ]
    )
    assert _inside(data, source, SOURCE, points).tolist() == [True, True, False, False, False]
    # The test follows the glass: tipped on its side, along its axis is still in.
    set_free_pose(model, data, "source", base + np.array([0, 0, 0.05]))
    adr = model.jnt_qposadr[model.body("source").jntadr[0]]
    data.qpos[adr + 3 : adr + 7] = [np.cos(np.pi / 4), np.sin(np.pi / 4), 0, 0]
    mujoco.mj_forward(model, data)
    axis = data.xmat[source].reshape(3, 3)[:, 2]
    inside = data.xpos[source] + 0.03 * axis
    assert _inside(data, source, SOURCE, inside[None]).tolist() == [True]


def test_success_needs_80_ml_in_the_target_for_half_a_second():
    task, model, data = _world(seed=1)
    target = data.xpos[model.body("target").id].copy()
    settled = data.xpos[_drops(model)].copy()  # all in the source

    def poured(count: int) -> np.ndarray:
        positions = settled.copy()
        for k in range(count):  # a column up the target's axis (a geometric check)
            positions[k] = target + np.array([0, 0, TARGET.floor + DROP_R + 0.003 * k])
        return positions

    # 26 of 30 (87 ml) in the target, 4 still in the source: success, after 0.5 s.
    _place_drops(model, data, poured(26))
    assert task.water(model, data)["in_target"] == pytest.approx(26 / 30)
    assert not task.evaluate(model, data).success
    data.time += 0.6
    assert task.evaluate(model, data).success
    # 22 of 30 (73 ml) is not enough, however long it stays.
    _place_drops(model, data, poured(22))
    assert not task.evaluate(model, data).success
    data.time += 1.0
    assert not task.evaluate(model, data).success
    # Nor is 26 with one still on its way (in the air between the glasses).
    positions = poured(26)
    positions[29] = (target + settled[0]) / 2 + [0, 0, 0.15]
    _place_drops(model, data, positions)
    data.time += 1.0
    assert not task.evaluate(model, data).success


def test_water_on_the_table_is_a_spill_and_a_tipped_target_a_failure():
    task, model, data = _world(seed=2)
    assert task.evaluate(model, data).failure is None
    positions = data.xpos[_drops(model)].copy()
    table = task.scene.table_height
    # Three particles (10 ml) on the table: at the limit, not over it.
    positions[:3] = [[0.30, 0.25 + 0.02 * k, table + DROP_R] for k in range(3)]
    _place_drops(model, data, positions)
    assert task.water(model, data)["spilled"] == pytest.approx(0.1)
    assert task.evaluate(model, data).failure is None
    positions[3] = [0.30, 0.32, table + DROP_R]
    _place_drops(model, data, positions)
    assert task.evaluate(model, data).failure == "water_spilled"
    # A particle in the air beside the glasses has not landed: not (yet) spilled.
    task, model, data = _world(seed=2)
    positions = data.xpos[_drops(model)].copy()
    positions[:5] = [[0.30, 0.25 + 0.02 * k, table + 0.10] for k in range(5)]
    _place_drops(model, data, positions)
    assert task.water(model, data)["spilled"] == 0.0
    assert task.evaluate(model, data).failure is None
    adr = model.jnt_qposadr[model.body("target").jntadr[0]]
    data.qpos[adr + 3 : adr + 7] = [np.cos(0.4), np.sin(0.4), 0, 0]  # 0.8 rad over
    mujoco.mj_forward(model, data)
    assert task.evaluate(model, data).failure == "target_tipped"


def test_a_source_knocked_over_spills_its_water_by_physics():
    """Tip the full source over by hand (no gripper near it) and let MuJoCo run: the
    water runs out onto the table, and the task says why it failed."""
    task, model, data = _world(seed=3)
    causes = set()
    for _ in _shoved_source(model, data):
        causes.add(task.evaluate(model, data).failure)
    assert "source_knocked_over" in causes
    assert task.water(model, data)["spilled"] > 0.5  # it ran out onto the table


def test_water_nothing_touches_sleeps_and_wakes_when_its_glass_is_shoved():
    """Island sleeping holds still only what is at rest: a heap nobody touches is frozen
    within a second, and a shove at the glass wakes it and the water runs out."""
    task, model, data = _world(seed=2)
    drops, source = _drops(model), model.body("source").id
    assert model.opt.enableflags & mujoco.mjtEnableBit.mjENBL_SLEEP
    for _ in range(500):
        mujoco.mj_step(model, data)
    assert data.body_awake[drops].sum() == 0 and data.body_awake[source] == 0
    for i in _shoved_source(model, data):
        if i == 0:
            assert data.body_awake[drops].all()
    assert task.water(model, data)["spilled"] > 0.5
