"""bowl_open: a cheap scene, placements that keep bowls and set-aside lids apart, and
breakage that comes from falls and tips, not from a draw."""

import itertools

import mujoco
import numpy as np
import pytest

from conftest import task_world
from teleguide.sim.tasks.base import set_free_pose
from teleguide.sim.tasks.bowl_open import (
    BEAD,
    BEAD_R,
    BOWL_R,
    LID_R,
    N_BOWLS,
    SET_ASIDE,
    _lid_on,
)


def _world(seed: int):
    return task_world("bowl_open", seed)


def _bowls(model, data) -> np.ndarray:
    return np.array([data.xpos[model.body(f"bowl{k}").id][:2] for k in range(N_BOWLS)])


def test_resting_scene_has_few_contacts():
    """Lids rest on one seat each, bowls on one foot: a few dozen contacts, not 100+
    (a lid on eight wall boxes made physics ten times slower)."""
    _, model, data = _world(0)
    for _ in range(200):
        mujoco.mj_step(model, data)
    assert data.ncon <= 30


@pytest.mark.parametrize("seed", range(20))
def test_placements_keep_bowls_and_set_aside_lids_apart(seed):
    _, model, data = _world(seed)
    bowls = _bowls(model, data)
    spots = bowls + SET_ASIDE[:2]
    for a, b in itertools.combinations(range(N_BOWLS), 2):
        assert np.linalg.norm(bowls[a] - bowls[b]) > 2 * BOWL_R + 0.009
        assert np.linalg.norm(spots[a] - spots[b]) > 2 * LID_R
    for spot, bowl in itertools.product(spots, bowls):
        # A lid set down there is clear of every bowl and its beads.
        assert np.linalg.norm(spot - bowl) > BOWL_R + LID_R
        assert abs(spot[1] - bowl[1]) > BEAD_R + BEAD + LID_R


def test_a_lid_falling_beside_the_bowls_breaks():
    task, model, data = _world(1)
    x = _bowls(model, data)[0, 0]
    set_free_pose(model, data, "lid0", [x, -0.25, task.scene.table_height + 0.06])
    causes = set()
    for _ in range(300):
        mujoco.mj_step(model, data)
        causes.add(task.evaluate(model, data).failure)
    assert "lid_dropped" in causes


def test_a_tipped_bowl_is_broken_and_a_resting_scene_is_not():
    task, model, data = _world(2)
    assert task.evaluate(model, data).failure is None
    jnt = model.body("bowl1").jntadr[0]
    adr = model.jnt_qposadr[jnt]
    data.qpos[adr + 3 : adr + 7] = [np.cos(0.25), np.sin(0.25), 0, 0]  # 0.5 rad about x
    mujoco.mj_forward(model, data)
    assert task.evaluate(model, data).failure == "bowl_tipped"


def test_a_hand_that_rose_without_the_lid_has_missed_the_grasp():
    task, model, data = _world(3)
    seen = task.objects(model, data)
    seen["right_tcp"] = seen["knob0"].copy()
    assert not _lid_on(0)(seen)  # at the knob, about to lift
    seen["right_tcp"] = seen["right_tcp"] + [0, 0, 0.045]
    assert _lid_on(0)(seen)  # up, the knob left behind
    seen["knob0"] = seen["knob0"] + [0, 0, 0.045]
    assert not _lid_on(0)(seen)  # up with the lid
