"""The goal value reads only the goal-frame positions, learns where episodes succeed
relative to the goal, and its NumPy inference gives what the network gives."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from teleguide.data.labels import Label
from teleguide.data.schema import CONTACT, ENVIRONMENT, STATE, state_names
from teleguide.data.transitions import Transitions
from teleguide.errors import CheckpointError, DatasetError
from teleguide.learn.export import GOAL_VALUE_FILE, NEAR_VALUE_FILE, GoalValue, NumpyModel
from teleguide.learn.goal_value import (
    fit_near_value,
    goal_inputs,
    no_failure_within,
    train_goal_value,
)
from teleguide.sim.tasks import get_task


def test_the_inputs_are_the_goal_frame_positions():
    names = get_task("peg_insert").feature_names()
    keys = (STATE, ENVIRONMENT, CONTACT)
    inputs = goal_inputs(keys, names)
    start = len(state_names())
    assert [names[i - start] for i in inputs] == ["peg@socket.x", "peg@socket.y", "peg@socket.z"]
    assert goal_inputs((STATE, CONTACT), names) == []
    assert goal_inputs(keys, ["cup.x", "cup.y"]) == []


def _episodes(n: int = 400, seed: int = 0) -> Transitions:
    """One frame per episode: a 2-D offset, and success where it is under 1 cm."""
    rng = np.random.default_rng(seed)
    obs = np.zeros((n, 5), np.float32)  # columns 1-3: the goal-frame position
    obs[:, 1:3] = rng.uniform(-0.03, 0.03, (n, 2))
    obs[:, 4] = rng.normal(size=n)  # not an input: the value must not read it
    success = np.linalg.norm(obs[:, 1:3], axis=1) < 0.01
    z = np.zeros(n, np.float32)
    return Transitions(
        observations=obs,
        actions=np.zeros((n, 1), np.float32),
        rewards=np.where(success, 1.0, -1.0).astype(np.float32),
        next_observations=obs,
        next_actions=np.zeros((n, 1), np.float32),
        dones=np.ones(n, np.float32),
        failure_soon=z,
        episode_index=np.arange(n),
        frame_index=np.zeros(n, np.int64),
    )


def test_it_learns_that_success_lies_near_the_goal(tmp_path):
    losses = train_goal_value(
        _episodes(), [1, 2, 3], tmp_path, 1500, 16, members=2, radius=1.0, batch_size=128
    )
    assert len(losses) == 2
    value = GoalValue.load(tmp_path)
    assert value is not None
    near = np.array([[0.0, 0.0, 0.0, 0.0, 5.0]])
    far = np.array([[0.0, 0.025, -0.02, 0.0, 5.0]])
    assert value.success(near)[0] > 0.5 > 0.1 > value.success(far)[0]
    other = near.copy()
    other[0, 4] = -5.0  # what it does not read changes nothing
    np.testing.assert_array_equal(value.success(near), value.success(other))
    # Toward the goal from an offset, the value rises: its slope points at the goal.
    assert value.covers(near)[0] and not value.covers(far + np.array([[0, 5.0, 0, 0, 0]]))[0]
    x = np.array([[0.0, 0.012, 0.0, 0.0, 0.0]])
    closer = x - np.array([[0.0, 0.002, 0.0, 0.0, 0.0]])
    assert value.success(closer)[0] > value.success(x)[0]


def test_a_checkpoint_without_one_has_none_and_a_broken_one_is_named(tmp_path):
    assert GoalValue.load(tmp_path) is None
    (tmp_path / GOAL_VALUE_FILE).write_bytes(b"not safetensors")
    with pytest.raises(CheckpointError, match=GOAL_VALUE_FILE):
        GoalValue.load(tmp_path)


def test_training_saves_it_beside_the_checkpoint(tiny_model):
    model = NumpyModel.load(tiny_model)
    assert model.goal_value is not None
    names = get_task("peg_insert").feature_names()
    s = np.zeros((3, model.obs_dim))
    p = model.goal_value.success(s)
    assert p.shape == (3,) and ((p >= 0) & (p <= 1)).all()
    assert len(model.goal_value.inputs) == 3 and names  # peg@socket.x, .y, .z


def test_too_few_frames_near_the_goal_is_refused(tmp_path):
    with pytest.raises(DatasetError, match="within 1e-06 m"):
        train_goal_value(_episodes(), [1, 2, 3], tmp_path, 10, radius=1e-6)


class _Labelled:
    """What no_failure_within reads of a dataset: its labels."""

    def __init__(self, labels):
        self.labels = labels


def test_the_near_term_label_is_no_failure_within_the_horizon():
    """Episode 0 fails at frame 6 of 8, episode 1 succeeds, episode 2 fails at an unknown
    frame (its last); the rows come in any order."""
    t = _episodes(19)
    episodes = np.repeat([0, 1, 2], [8, 8, 3])
    frames = np.concatenate([np.arange(8), np.arange(8), np.arange(3)])
    order = np.random.default_rng(0).permutation(19)
    t = Transitions(
        **{**t.__dict__, "episode_index": episodes[order], "frame_index": frames[order]}
    )
    labels = {0: Label(False, 6), 1: Label(True), 2: Label(False)}
    safe = no_failure_within(_Labelled(labels), t, horizon=2)
    want = np.concatenate(
        [np.arange(8) < 4, np.ones(8, bool), np.arange(3) < 0]  # from frame f - H on: failing
    )
    np.testing.assert_array_equal(safe, want[order])


def test_the_near_term_value_is_trained_and_refitted_beside_the_checkpoint(tiny_model, tmp_path):
    tiny_model = Path(shutil.copytree(tiny_model, tmp_path / "model"))  # the fixture stays whole
    model = NumpyModel.load(tiny_model)
    assert model.near_value is not None
    assert list(model.near_value.inputs) == list(model.goal_value.inputs)
    meta = json.loads((tiny_model / "near_value.json").read_text())
    assert meta["horizon_frames"] == 50 and meta["scale_m"] == 0.01
    before = (tiny_model / NEAR_VALUE_FILE).read_bytes()
    fit_near_value(tiny_model)  # the same settings on the same episodes: the same weights
    assert (tiny_model / NEAR_VALUE_FILE).read_bytes() == before
    (tiny_model / NEAR_VALUE_FILE).write_bytes(b"not safetensors")
    with pytest.raises(CheckpointError, match=NEAR_VALUE_FILE):
        NumpyModel.load(tiny_model)
    fit_near_value(tiny_model)  # and a broken one is written again
    assert (tiny_model / NEAR_VALUE_FILE).read_bytes() == before
