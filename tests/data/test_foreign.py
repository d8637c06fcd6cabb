"""Datasets written elsewhere: several episodes per file, variable-size lists, pandas
task index, outcomes from a labels file."""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from conftest import lerobot_style
from teleguide.data.inspect import verify_dataset
from teleguide.data.reader import load_dataset
from teleguide.data.transitions import build_transitions
from teleguide.errors import DatasetError


def test_a_lerobot_dataset_trains_with_a_labels_file(tmp_path):
    root = tmp_path / "towel"
    state, action = lerobot_style(root, [5, 3, 4])
    labels = tmp_path / "labels.json"
    labels.write_text(
        json.dumps(
            {"0": "success", "1": "failure", "2": {"outcome": "failure", "failure_frame": 1}}
        )
    )
    dataset = load_dataset(root, labels=labels)
    dataset.validate()
    assert dataset.fps == 10 and dataset.tasks == {0: "fold the towel"}
    np.testing.assert_array_equal(dataset.episode(1)["observation.state"], state[5:8])
    t = build_transitions(dataset, horizon=1, observation_keys=("observation.state",))
    np.testing.assert_array_equal(t.observations, state)
    np.testing.assert_array_equal(t.actions, action)
    # Episode 1 has no failure frame: it fails at its last frame.
    np.testing.assert_array_equal(t.failure_soon[5:8], [0, 1, 1])
    np.testing.assert_array_equal(t.failure_soon[8:], [1, 1, 1, 1])


def _episodes_json(tmp_path):
    """Labels as a new user writes them: under "episodes", with boolean success."""
    path = tmp_path / "labels.json"
    episodes = {
        "0": {"success": True, "failure_frame": None},
        "1": {"success": False, "failure_frame": None},
        "2": {"success": False, "failure_frame": 1},
    }
    path.write_text(json.dumps({"episodes": episodes}))
    return path


def test_transitions_from_an_episodes_labels_json(tmp_path):
    root = tmp_path / "towel"
    state, _ = lerobot_style(root, [5, 3, 4])
    dataset = load_dataset(root, labels=_episodes_json(tmp_path))
    t = build_transitions(dataset, horizon=1, observation_keys=("observation.state",))
    np.testing.assert_array_equal(t.observations, state)
    np.testing.assert_array_equal(t.rewards, [1.0] * 5 + [-1.0] * 7)
    np.testing.assert_array_equal(t.failure_soon, [0] * 5 + [0, 1, 1] + [1, 1, 1, 1])


def _set(table: pa.Table, name: str, values) -> pa.Table:
    return table.set_column(table.column_names.index(name), name, pa.array(values, pa.int64()))


def _shifted(table: pa.Table) -> pa.Table:
    return _set(table, "index", np.arange(12) + (np.arange(12) >= 8))


def _unlisted(table: pa.Table) -> pa.Table:
    return pa.concat_tables([table, _set(table.slice(0, 1), "episode_index", [3])])


@pytest.mark.parametrize(
    "change, message",
    [
        # episode 1's last frame lost from a file of three episodes
        (lambda t: pa.concat_tables([t.slice(0, 7), t.slice(8)]), r", episode 1: 2 frames"),
        # episode 2's rows shifted off its dataset_from_index..dataset_to_index
        (_shifted, r", episode 2: rows 9\.\.13, metadata says 8\.\.12"),
        (_unlisted, r": rows of episodes \[3\] not in meta/episodes"),
    ],
)
def test_verify_reads_a_file_of_several_episodes(tmp_path, change, message):
    root = tmp_path / "towel"
    lerobot_style(root, [5, 3, 4])
    labels = _episodes_json(tmp_path)
    summary = verify_dataset(root, labels=labels)
    assert (summary["files"], summary["data_files"], summary["frames"]) == (4, 1, 12)
    path = root / "data" / "chunk-000" / "file-000.parquet"
    pq.write_table(change(pq.read_table(path)), path)
    with pytest.raises(DatasetError, match=rf"file-000\.parquet{message}"):
        verify_dataset(root, labels=labels)


def test_training_runs_on_a_dataset_recorded_elsewhere(tmp_path, tiny_learn):
    """Other feature names, no environment state, several episodes per file, outcomes
    from a labels JSON: trained and scored end to end with every warning metric."""
    from teleguide.learn.train import train

    root = tmp_path / "towel"
    lengths = [40, 36, 30, 44, 32, 40, 36, 48, 40, 44]
    lerobot_style(root, lengths, state_key="observation.qpos", action_key="action.joints")
    labels = tmp_path / "labels.json"
    entries = {str(i): {"success": i % 3 != 0, "failure_frame": None} for i in range(10)}
    labels.write_text(json.dumps({"episodes": entries}))
    config = tiny_learn(
        steps=4, save_every=4, observation_keys=("observation.qpos",), action_key="action.joints"
    )
    metrics = train(root, tmp_path / "model", config, labels=labels, progress=False)
    assert metrics["heldout_episodes"] >= 2 and metrics["heldout_failures"] >= 1
    for key in ("time_matched_auroc", "early_auroc_0_5s", "lead_time_median_s"):
        assert key in metrics and key in metrics["references"]["logistic"]
    assert 0.0 <= metrics["time_matched_auroc"] <= 1.0
    saved = json.loads((tmp_path / "model" / "config.json").read_text())
    assert saved["dataset"]["observation_keys"] == ["observation.qpos"]
    assert saved["dataset"]["action_key"] == "action.joints"
    # The warning is fitted on training episodes the critic never trained on.
    critic, fitted = (set(saved["dataset"][k]) for k in ("train_episodes", "calibration_episodes"))
    assert fitted and not critic & fitted
    assert not (critic | fitted) & set(saved["dataset"]["heldout_episodes"])
