"""r_t broadcasting, y^(H) at the edges, labels files, and the transitions."""

from __future__ import annotations

import json

import numpy as np
import pytest

from teleguide.data.labels import Label, failure_within, load_labels, step_rewards
from teleguide.data.lerobot import DatasetError
from teleguide.data.reader import load_dataset
from teleguide.data.transitions import build_transitions


@pytest.mark.parametrize("length", [1, 2, 17])
@pytest.mark.parametrize("success", [True, False])
def test_reward_is_the_outcome_at_every_step(length, success):
    r = step_rewards(length, success)
    assert r.shape == (length,) and set(r) == {1.0 if success else -1.0}


@pytest.mark.parametrize(
    ("length", "frame", "horizon", "expected"),
    [
        (6, 0, 2, [1, 1, 1, 1, 1, 1]),  # failure at the first frame
        (6, 5, 2, [0, 0, 0, 1, 1, 1]),  # at the last frame: x_{t+1..t+2} reach it from t=3
        (6, 3, 1, [0, 0, 1, 1, 1, 1]),
        (4, 2, 10, [1, 1, 1, 1]),  # H longer than the episode
        (4, 9, 1, [0, 0, 1, 1]),  # a failure frame past the end is the last frame
        (5, None, 3, [0, 0, 0, 0, 0]),  # success
    ],
)
def test_failure_within_horizon_at_the_edges(length, frame, horizon, expected):
    np.testing.assert_array_equal(failure_within(length, frame, horizon), expected)


def test_horizon_must_be_positive():
    with pytest.raises(ValueError):
        failure_within(5, 2, 0)


def test_labels_from_json_and_bad_labels(tmp_path):
    path = tmp_path / "labels.json"
    path.write_text(json.dumps({"0": "success", "3": {"outcome": "failure", "failure_frame": 7}}))
    labels = load_labels(path)
    assert labels[0].success and labels[0].failure_frame is None
    assert not labels[3].success and labels[3].failure_frame == 7
    path.write_text(json.dumps({"0": "maybe"}))
    with pytest.raises(DatasetError, match="'maybe' is not success/failure"):
        load_labels(path)
    bad = tmp_path / "labels.csv"
    bad.write_text("episode,result\n0,success\n")
    with pytest.raises(DatasetError, match="episode_index and outcome"):
        load_labels(bad)


def test_transitions_follow_the_episodes(collected):
    dataset = load_dataset(collected)
    horizon = 10
    t = build_transitions(dataset, horizon)
    assert len(t) == dataset.num_frames
    assert (
        t.observations.shape[1]
        == 60 + dataset.features["observation.environment_state"]["shape"][0]
    )
    assert t.actions.shape == (len(t), 16)
    for row in dataset.episodes:
        rows = t.episode_index == row["episode_index"]
        n = row["length"]
        assert rows.sum() == n
        dones = t.dones[rows]
        assert dones[-1] == 1.0 and not dones[:-1].any()
        obs, nxt = t.observations[rows], t.next_observations[rows]
        np.testing.assert_array_equal(nxt[:-1], obs[1:])
        np.testing.assert_array_equal(t.next_actions[rows][:-1], t.actions[rows][1:])
        y = t.failure_soon[rows]
        if row["outcome"] == "success":
            assert not y.any() and set(t.rewards[rows]) == {1.0}
        else:
            f = row["failure_frame"]
            np.testing.assert_array_equal(np.flatnonzero(y), np.arange(max(f - horizon, 0), n))
            assert set(t.rewards[rows]) == {-1.0}
    held = t.select(t.episode_index == 0)
    assert len(held) == dataset.episodes[0]["length"]


def test_a_failure_without_a_known_frame_fails_at_its_last_frame():
    assert Label(True).failure_at(10) is None
    assert Label(False, 4).failure_at(10) == 4
    assert Label(False).failure_at(10) == 9
