"""Crash safety, resuming, and clear errors for damaged or invalid datasets."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from teleguide.data.reader import load_dataset
from teleguide.data.writer import DatasetWriter
from teleguide.errors import DatasetError
from teleguide.sim.collect import CollectConfig, collect

COLLECT = (
    "from pathlib import Path\n"
    "from teleguide.sim.collect import CollectConfig, collect\n"
    "collect(CollectConfig('cup_handover', operators='expert', episodes=50, seed=7,"
    " out=Path({out!r})), progress=False)\n"
)


def _finished(root) -> int:
    return len(list((root / "meta" / "episodes").glob("*/*.parquet")))


def test_sigkill_mid_episode_leaves_the_finished_episodes_and_resume_appends(tmp_path):
    root = tmp_path / "killed"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, "-c", COLLECT.format(out=str(root))], env=env)
    try:
        deadline = time.monotonic() + 240
        while _finished(root) < 2 if root.exists() else True:
            assert proc.poll() is None, "collection ended before it could be killed"
            assert time.monotonic() < deadline, "collection too slow to reach two episodes"
            time.sleep(0.05)
        time.sleep(0.4)  # well inside the next episode's simulation (each takes seconds)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    finished = _finished(root)
    dataset = load_dataset(root)
    dataset.validate()
    assert len(dataset.episodes) == finished >= 2
    assert [e["seed"] for e in dataset.episodes] == [7 + i for i in range(finished)]
    for row in dataset.episodes:
        frames = dataset.episode(row["episode_index"])
        assert frames["next.done"][-1] and len(frames["timestamp"]) == row["length"]

    summary = collect(
        CollectConfig("cup_handover", operators="expert", episodes=finished + 1, seed=7, out=root),
        progress=False,
    )
    resumed = load_dataset(root)
    resumed.validate()
    assert summary["episodes"] == finished + 1 == len(resumed.episodes)
    assert [e["seed"] for e in resumed.episodes] == [7 + i for i in range(finished + 1)]
    assert resumed.episodes[-1]["dataset_from_index"] == dataset.num_frames
    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["total_episodes"] == finished + 1 and info["total_frames"] == resumed.num_frames


def test_resume_removes_what_a_killed_write_left(dataset_copy, collection):
    orphan = dataset_copy / "data" / "chunk-000" / "file-003.parquet"
    pq.write_table(pa.table({"x": [1.0]}), orphan)
    partial = dataset_copy / "data" / "chunk-000" / ".file-004.parquet.tmp"
    partial.write_bytes(b"PAR1 half a file")
    collect(CollectConfig(**{**collection.__dict__, "out": dataset_copy}), progress=False)
    assert not orphan.exists() and not partial.exists()
    assert len(load_dataset(dataset_copy).episodes) == 3  # nothing run twice


def test_truncated_data_file_is_a_clear_error_naming_it(dataset_copy):
    path = dataset_copy / "data" / "chunk-000" / "file-001.parquet"
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    dataset = load_dataset(dataset_copy)
    dataset.episode(0)  # the others still read
    with pytest.raises(DatasetError, match=r"file-001\.parquet.*corrupt or truncated"):
        dataset.episode(1)


def test_corrupt_episode_metadata_and_info_are_clear_errors(dataset_copy):
    meta = dataset_copy / "meta" / "episodes" / "chunk-000" / "file-002.parquet"
    meta.write_bytes(b"not parquet at all")
    with pytest.raises(DatasetError, match=r"file-002\.parquet"):
        load_dataset(dataset_copy)
    (dataset_copy / "meta" / "info.json").write_text("{ truncated")
    with pytest.raises(DatasetError, match=r"info\.json"):
        load_dataset(dataset_copy)


def _rewrite(path, change):
    table = pq.read_table(path)
    pq.write_table(change(table), path)


def test_missing_feature_wrong_shape_and_nan_are_named(dataset_copy):
    path = dataset_copy / "data" / "chunk-000" / "file-000.parquet"
    original = pq.read_table(path)
    _rewrite(path, lambda t: t.drop_columns(["action"]))
    with pytest.raises(DatasetError, match="feature 'action' is missing"):
        load_dataset(dataset_copy).episode(0)

    pq.write_table(original, path)
    info_path = dataset_copy / "meta" / "info.json"
    info = json.loads(info_path.read_text())
    info["features"]["action"]["shape"] = [15]
    info_path.write_text(json.dumps(info))
    with pytest.raises(DatasetError, match="'action' has width 16, expected \\[15\\]"):
        load_dataset(dataset_copy).episode(0)
    info["features"]["action"]["shape"] = [16]
    info_path.write_text(json.dumps(info))

    def poison(table):
        reward = table.column("next.reward").to_numpy().copy()
        reward[3] = np.nan
        i = table.column_names.index("next.reward")
        return table.set_column(i, "next.reward", pa.array(reward, pa.float32()))

    _rewrite(path, poison)
    with pytest.raises(DatasetError, match=r"episode 0: feature .next\.reward. has NaN"):
        load_dataset(dataset_copy).episode(0)


def test_episode_without_outcome_needs_a_labels_file(dataset_copy, tmp_path):
    for path in (dataset_copy / "meta" / "episodes").glob("*/*.parquet"):
        _rewrite(path, lambda t: t.drop_columns(["outcome", "failure_frame"]))
    with pytest.raises(DatasetError, match="episode 0 has no outcome"):
        load_dataset(dataset_copy)
    labels = tmp_path / "labels.csv"
    labels.write_text("episode_index,outcome,failure_frame\n0,failure,12\n1,success,\n2,1,\n")
    dataset = load_dataset(dataset_copy, labels=labels)
    assert dataset.labels[0].failure_frame == 12 and not dataset.labels[0].success
    assert dataset.labels[1].success and dataset.labels[2].success


@pytest.mark.parametrize(
    "fault, message",
    [
        ("nan", r"'action' has NaN or infinite values"),
        ("width", r"'action' has width 15, expected \[16\]"),
        ("missing", r"missing \['action'\]"),
    ],
)
def test_the_writer_refuses_bad_frames_and_writes_nothing(collected, tmp_path, fault, message):
    """What the reader would refuse is never written: same checks, same words."""
    source = load_dataset(collected)
    index_keys = ("frame_index", "episode_index", "index", "task_index")
    frames = {k: v for k, v in source.episode(0).items() if k not in index_keys}
    if fault == "nan":
        frames["action"] = frames["action"].copy()
        frames["action"][3, 2] = np.nan
    elif fault == "width":
        frames["action"] = frames["action"][:, :15]
    else:
        del frames["action"]
    writer = DatasetWriter(tmp_path / "copy", source.fps, source.features)
    with pytest.raises(DatasetError, match=message):
        writer.add_episode(frames, "task", {})
    assert writer.episodes == []
