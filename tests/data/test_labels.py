"""r_t broadcasting, y^(H) at the edges, labels files, and the transitions."""

from __future__ import annotations

import json

import numpy as np
import pytest

from teleguide.data.labels import Label, failure_within, load_labels, step_rewards
from teleguide.data.reader import load_dataset
from teleguide.data.transitions import build_transitions
from teleguide.errors import ConfigError, DatasetError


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
    with pytest.raises(ConfigError):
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


# Episode 0 succeeds, 1 fails at frame 12, 2 fails at an unknown frame.
EXPECTED = {0: Label(True), 1: Label(False, 12), 2: Label(False)}
SHAPES = {
    "bare.json": {"0": "success", "1": {"outcome": "failure", "failure_frame": 12}, "2": "failure"},
    "episodes.json": {
        "episodes": {
            "0": {"success": True, "failure_frame": None},
            "1": {"success": False, "failure_frame": 12},
            "2": {"success": False, "failure_frame": None},
        }
    },
    "success01.json": {"0": {"success": 1}, "1": {"success": 0, "failure_frame": 12}, "2": 0},
    "both.json": {
        "0": {"success": True, "outcome": "success", "failure_frame": 3},  # ignored: a success
        "1": {"success": False, "outcome": "failure", "failure_frame": 12},
        "2": {"success": False, "outcome": "failure", "failure_frame": -1},
    },
    "bools.json": {"0": True, "1": {"success": False, "failure_frame": 12}, "2": False},
    "list.json": [
        {"episode_index": 2, "success": False},
        {"episode_index": 0, "success": True},
        {"episode_index": 1, "outcome": "failure", "failure_frame": 12},
    ],
    "episodes_list.json": {
        "episodes": [
            {"episode_index": 0, "success": True, "failure_frame": None},
            {"episode_index": 1, "success": False, "failure_frame": 12},
            {"episode_index": 2, "success": False, "failure_frame": None},
        ]
    },
    "outcome.csv": "episode_index,outcome,failure_frame\n0,success,\n1,failure,12\n2,0,-1\n",
    "success.csv": "episode_index,success,failure_frame\n0,true,\n1,FALSE,12\n2,0,\n",
    "spreadsheet.csv": (
        "\ufeffepisode_index, success, failure_frame\r\n0, 1, \r\n1, 0, 12\r\n2, 0,\r\n"
    ),
    "both.csv": (
        "episode_index,outcome,success,failure_frame\n0,success,1,\n1,failure,0,12\n2,,0,\n"
    ),
}


def _write(tmp_path, name: str, content) -> object:
    path = tmp_path / name
    path.write_text(content if isinstance(content, str) else json.dumps(content))
    return path


@pytest.mark.parametrize("name", SHAPES)
def test_every_labels_shape_gives_the_same_labels(tmp_path, name):
    assert load_labels(_write(tmp_path, name, SHAPES[name])) == EXPECTED


BAD = {
    "not_a_mapping.json": ({"episodes": "all good"}, r"expected \{\"episodes\": \{\"<index>\""),
    "list_of_outcomes.json": (["success", "failure"], r"expected .*\"episode_index\": <int>"),
    "other_key.json": (
        {"labels": {"0": "success"}},
        r"episode index 'labels' is not an integer; expected \{\"episodes\"",
    ),
    "no_outcome.json": ({"0": {"result": "success"}}, r"episode 0: .*; expected \{\"episodes\""),
    "disagree.json": (
        {"episodes": {"4": {"success": True, "outcome": "failure"}}},
        r"episode 4: success True contradicts outcome 'failure'",
    ),
    "maybe.json": ({"0": {"success": "maybe"}}, r"episode 0: success 'maybe' is not true/false"),
    "twice.json": (
        [{"episode_index": 0, "success": True}, {"episode_index": 0, "success": False}],
        r"episode 0 is labelled twice",
    ),
    "frame.json": (
        {"1": {"success": False, "failure_frame": 1.5}},
        r"episode 1: failure frame 1\.5",
    ),
    "columns.csv": (
        "episode,result\n0,success\n",
        r"columns episode_index and outcome \(or success\)",
    ),
    "yes.csv": ("episode_index,success\n0,yes\n", r"episode 0: success 'yes' is not true/false"),
    "disagree.csv": (
        "episode_index,outcome,success\n3,success,0\n",
        r"episode 3: success '0' contradicts",
    ),
    "empty_cell.csv": ("episode_index,success\n5,\n", r"episode 5: no outcome"),
}


@pytest.mark.parametrize("name", BAD)
def test_bad_labels_are_one_line_naming_the_file(tmp_path, name):
    content, message = BAD[name]
    path = _write(tmp_path, name, content)
    with pytest.raises(DatasetError, match=message) as raised:
        load_labels(path)
    assert str(raised.value).startswith(f"{path}: ") and "\n" not in str(raised.value)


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
