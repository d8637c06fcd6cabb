"""inspect --verify: every file read whole, the first damaged one named."""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from teleguide.data.inspect import format_verification, verify_dataset
from teleguide.data.reader import load_dataset
from teleguide.errors import DatasetError


def _data(root, file: int):
    return root / "data" / "chunk-000" / f"file-{file:03d}.parquet"


def test_a_written_dataset_verifies(collected):
    summary = verify_dataset(collected)
    frames = load_dataset(collected).num_frames
    # info, 3 episode-metadata files, tasks, stats, 3 data files
    assert summary == {
        "root": str(collected),
        "files": 9,
        "data_files": 3,
        "episodes": 3,
        "frames": frames,
    }
    assert format_verification(summary) == f"verified  3 data files, {frames} frames: all readable"


def test_a_truncated_data_file_is_named_the_first_in_sorted_order(dataset_copy):
    for file in (2, 1):
        path = _data(dataset_copy, file)
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    load_dataset(dataset_copy)  # the metadata alone looks whole
    with pytest.raises(DatasetError, match=r"file-001\.parquet: corrupt or truncated"):
        verify_dataset(dataset_copy)


def test_a_data_file_with_fewer_rows_than_the_metadata_is_named(dataset_copy):
    path = _data(dataset_copy, 2)
    table = pq.read_table(path)
    pq.write_table(table.slice(0, table.num_rows - 5), path)
    message = rf"file-002\.parquet, episode 2: {table.num_rows - 5} frames, metadata says"
    with pytest.raises(DatasetError, match=message):
        verify_dataset(dataset_copy)


def test_a_nan_in_a_float_feature_is_named(dataset_copy):
    path = _data(dataset_copy, 1)
    table = pq.read_table(path)
    action = table.column("action").combine_chunks()
    values = action.flatten().to_numpy().copy()
    values[40] = np.nan
    poisoned = pa.FixedSizeListArray.from_arrays(pa.array(values), action.type.list_size)
    pq.write_table(table.set_column(table.column_names.index("action"), "action", poisoned), path)
    with pytest.raises(
        DatasetError, match=r"file-001\.parquet, episode 1: feature 'action' has NaN"
    ):
        verify_dataset(dataset_copy)


def test_stale_totals_and_bad_statistics_are_named(dataset_copy):
    info_path = dataset_copy / "meta" / "info.json"
    info = json.loads(info_path.read_text())
    info_path.write_text(json.dumps({**info, "total_frames": info["total_frames"] + 1}))
    with pytest.raises(DatasetError, match=r"info\.json: total_frames \d+, meta/episodes has"):
        verify_dataset(dataset_copy)
    info_path.write_text(json.dumps(info))

    stats_path = dataset_copy / "meta" / "stats.json"
    stats = json.loads(stats_path.read_text())
    stats["action"]["mean"][3] = float("nan")
    stats_path.write_text(json.dumps(stats))
    with pytest.raises(DatasetError, match=r"stats\.json: feature 'action/mean' has NaN"):
        verify_dataset(dataset_copy)
    stats["action"]["mean"] = stats["action"]["mean"][:15]
    stats_path.write_text(json.dumps(stats))
    with pytest.raises(DatasetError, match=r"stats\.json: feature 'action/mean' has width 15"):
        verify_dataset(dataset_copy)
