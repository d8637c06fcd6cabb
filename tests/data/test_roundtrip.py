"""Collect, read back, every value equal; the on-disk layout is LeRobot v3."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq

from teleguide.data.reader import load_dataset
from teleguide.data.schema import ACTION, STATE
from teleguide.sim.episode import episode_frames, episode_record
from teleguide.sim.rollout import run_episode


def test_every_value_reads_back_equal(collected, collection):
    dataset = load_dataset(collected)
    assert [e["episode_index"] for e in dataset.episodes] == [0, 1, 2]
    start = 0
    for i in range(collection.episodes):
        episode = run_episode(
            collection.task, collection.method, "intermediate", collection.seed + i
        )
        expected = episode_frames(episode)
        got = dataset.episode(i)
        for key, values in expected.items():
            np.testing.assert_array_equal(got[key].reshape(values.shape), values, err_msg=key)
        n = len(expected["timestamp"])
        np.testing.assert_array_equal(got["frame_index"], np.arange(n))
        np.testing.assert_array_equal(got["index"], np.arange(start, start + n))
        assert set(got["episode_index"]) == {i}
        start += n
        row = dataset.episodes[i]
        for key, value in episode_record(episode, "intermediate").items():
            assert row[key] == value or (value != value and row[key] != row[key]), key
        label = dataset.labels[i]
        assert label.success == (row["outcome"] == "success")
        assert (label.failure_frame is None) == label.success
    assert dataset.num_frames == start


def test_failed_episode_is_labelled_in_every_frame(collected):
    dataset = load_dataset(collected)
    failed = [e for e in dataset.episodes if e["outcome"] == "failure"]
    assert failed, "the fixture should hold a failure"
    for row in failed:
        frames = dataset.episode(row["episode_index"])
        assert set(frames["next.reward"]) == {-1.0}
        assert frames["next.done"][-1] and not frames["next.done"][:-1].any()
        assert not frames["next.success"].any()
        assert 0 <= row["failure_frame"] < row["length"]
        assert row["cause"] != "success"


def test_layout_opens_with_pyarrow_alone_and_info_has_what_lerobot_requires(collected):
    info = json.loads((collected / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v3.0"
    for key in (
        "fps",
        "features",
        "total_episodes",
        "total_frames",
        "total_tasks",
        "chunks_size",
        "data_path",
        "video_path",
        "splits",
        "robot_type",
        "data_files_size_in_mb",
        "video_files_size_in_mb",
    ):
        assert key in info, key
    assert info["fps"] == 25 and info["total_episodes"] == 3
    for name in (
        STATE,
        ACTION,
        "next.reward",
        "next.done",
        "next.success",
        "timestamp",
        "frame_index",
        "episode_index",
        "index",
        "task_index",
    ):
        assert name in info["features"], name
    state = info["features"][STATE]
    assert state["shape"] == [len(state["names"])] and state["names"][0] == "left_joint1.pos"

    frames = 0
    for chunk in sorted((collected / "data").iterdir()):
        for path in sorted(chunk.glob("file-*.parquet")):
            table = pq.read_table(path)
            assert set(info["features"]) <= set(table.column_names)
            assert table.schema.field(STATE).type.list_size == state["shape"][0]
            frames += table.num_rows
    assert frames == info["total_frames"]
    episodes = pq.read_table(collected / "meta" / "episodes" / "chunk-000" / "file-000.parquet")
    for column in (
        "episode_index",
        "tasks",
        "length",
        "data/chunk_index",
        "data/file_index",
        "dataset_from_index",
        "dataset_to_index",
        "stats/action/mean",
    ):
        assert column in episodes.column_names, column
    tasks = pq.read_table(collected / "meta" / "tasks.parquet")
    assert tasks.column("task_index").to_pylist() == [0]
    assert b"pandas" in tasks.schema.metadata  # the task strings are pandas' index
    stats = json.loads((collected / "meta" / "stats.json").read_text())
    assert stats[ACTION]["count"] == [info["total_frames"]]
    assert len(stats[ACTION]["mean"]) == info["features"][ACTION]["shape"][0]


def test_stats_json_matches_the_frames(collected):
    dataset = load_dataset(collected)
    stats = json.loads((collected / "meta" / "stats.json").read_text())
    actions = np.concatenate(
        [dataset.episode(e["episode_index"])[ACTION] for e in dataset.episodes]
    ).astype(np.float64)
    np.testing.assert_allclose(stats[ACTION]["mean"], actions.mean(0), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(stats[ACTION]["std"], actions.std(0), rtol=1e-6, atol=1e-9)
    np.testing.assert_array_equal(stats[ACTION]["min"], actions.min(0))
    np.testing.assert_array_equal(stats[ACTION]["max"], actions.max(0))
