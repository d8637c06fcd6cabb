"""Crash-safe LeRobot v3 writer: episode by episode, resumable.

Each finished episode becomes one mp4 file per video feature (camera), one data file
and one episode-metadata file, in that order, each written to a temporary name, synced
and renamed into place, and then ``info.json`` and ``stats.json`` are rewritten the
same way. Videos follow the data files' layout: one file per episode, the same chunk
and file index. The episode-metadata files are the record of what is in the
dataset: a process killed at any instant leaves every finished episode readable and
nothing of the unfinished one, and opening the folder again cleans what a killed write
left behind and appends after the last finished episode.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pyarrow as pa

from teleguide.data import lerobot as fmt
from teleguide.data import video
from teleguide.errors import DatasetError

ROBOT_TYPE = "xarm7_bimanual"


class DatasetWriter:
    """Appends episodes to the dataset at ``root`` (created, or resumed when it exists)."""

    def __init__(
        self, root: Path, fps: int, features: dict[str, dict], robot_type: str = ROBOT_TYPE
    ):
        self.root = Path(root)
        self.fps, self.features, self.robot_type = int(fps), features, robot_type
        self.videos = [k for k, f in features.items() if f["dtype"] == "video"]
        self.episodes: list[dict] = []  # metadata rows, in episode order
        self.tasks: list[str] = []
        # Statistics of all finished episodes so far, folded in one episode at a time
        # (pooled statistics combine exactly), not recomputed from every episode.
        self._stats: dict[str, dict[str, np.ndarray]] | None = None
        if (self.root / fmt.INFO_PATH).exists():
            self._resume()
        self._write_info()

    @property
    def total_frames(self) -> int:
        """Frames in the finished episodes."""
        return sum(int(e["length"]) for e in self.episodes)

    def _resume(self) -> None:
        from teleguide.data.reader import read_episode_metadata

        info = fmt.read_json(self.root / fmt.INFO_PATH)
        if info.get("fps") != self.fps or info.get("features") != self.features:
            had = info.get("features") or {}
            differ = sorted(k for k in {*had, *self.features} if had.get(k) != self.features.get(k))
            raise DatasetError(
                f"{self.root}: an existing dataset with other features or fps (fps "
                f"{info.get('fps')} against {self.fps}; features that differ: {differ}); "
                "write to a new folder or collect the same kind of episodes"
            )
        self.episodes = read_episode_metadata(self.root)
        if (self.root / fmt.TASKS_PATH).exists():
            tasks = fmt.read_tasks(self.root)
            self.tasks = [tasks[i] for i in sorted(tasks)]
        for row in self.episodes:
            self._fold(_row_stats(row, self.features))
        self._clean()

    def _clean(self) -> None:
        """Remove temporary files, and data and video files no finished episode refers to."""
        kept = set()
        for e in self.episodes:
            kept.add(
                self.root
                / fmt.DATA_PATH.format(
                    chunk_index=e["data/chunk_index"], file_index=e["data/file_index"]
                )
            )
            for key in self.videos:
                kept.add(self._video_path(key, e))
        for folder in ("data", "meta", "videos"):
            for path in (self.root / folder).rglob(".*.tmp"):
                path.unlink()
        for pattern in ("data/**/*.parquet", "videos/**/*.mp4"):
            for path in self.root.glob(pattern):
                if path not in kept:
                    path.unlink()

    def _video_path(self, key: str, row: dict) -> Path:
        return self.root / fmt.VIDEO_PATH.format(
            video_key=key,
            chunk_index=row[f"videos/{key}/chunk_index"],
            file_index=row[f"videos/{key}/file_index"],
        )

    def _task_index(self, task: str) -> int:
        if task not in self.tasks:
            self.tasks.append(task)
            fmt.write_table(self.root / fmt.TASKS_PATH, fmt.tasks_table(self.tasks))
        return self.tasks.index(task)

    def add_episode(self, frames: dict[str, np.ndarray], task: str, record: dict) -> int:
        """Write one finished episode: ``frames`` maps every non-index feature to its
        (T, ...) values; ``record`` holds the episode's metadata (outcome, cause...).
        Returns its episode index."""
        length = self._check(frames)
        index = len(self.episodes)
        start = self.total_frames
        columns = dict(frames)
        columns["frame_index"] = np.arange(length, dtype=np.int64)
        columns["episode_index"] = np.full(length, index, dtype=np.int64)
        columns["index"] = np.arange(start, start + length, dtype=np.int64)
        columns["task_index"] = np.full(length, self._task_index(task), dtype=np.int64)
        chunk, file = fmt.chunk_file(index)
        # Videos first, then the data, then the episode's metadata row: until that row is
        # written nothing refers to the others, and resuming removes them.
        places = {}
        stamps = frames.get("timestamp", np.arange(length) / self.fps)
        for key in self.videos:
            places.update(
                {
                    f"videos/{key}/chunk_index": chunk,
                    f"videos/{key}/file_index": file,
                    f"videos/{key}/from_timestamp": 0.0,
                    f"videos/{key}/to_timestamp": length / self.fps,
                }
            )
            path = self._video_path(key, places)
            video.write_video(path, frames[key], stamps, self.features[key])
        tabular = {k: f for k, f in self.features.items() if f["dtype"] != "video"}
        table = pa.table({k: fmt.to_arrow(columns[k], f) for k, f in tabular.items()})
        data_path = self.root / fmt.DATA_PATH.format(chunk_index=chunk, file_index=file)
        fmt.write_table(data_path, table)

        stats = {k: fmt.feature_stats(columns[k]) for k in tabular}
        stats.update({k: video.image_stats(columns[k]) for k in self.videos})
        row = {
            "episode_index": index,
            "tasks": [task],
            "length": length,
            "data/chunk_index": chunk,
            "data/file_index": file,
            "dataset_from_index": start,
            "dataset_to_index": start + length,
            "meta/episodes/chunk_index": chunk,
            "meta/episodes/file_index": file,
            **places,
            **record,
        }
        meta = {k: [v] for k, v in row.items()}
        for key, values in stats.items():
            for stat, value in values.items():
                meta[f"stats/{key}/{stat}"] = [value.tolist()]
        episodes_path = self.root / fmt.EPISODES_PATH.format(chunk_index=chunk, file_index=file)
        fmt.write_table(episodes_path, pa.table(meta))

        self.episodes.append(row)
        self._fold(stats)
        self._write_info()
        return index

    def _check(self, frames: dict[str, np.ndarray]) -> int:
        expected = [
            k
            for k in self.features
            if k not in ("frame_index", "episode_index", "index", "task_index")
        ]
        missing = sorted(set(expected) - set(frames))
        unknown = sorted(set(frames) - set(expected))
        if missing or unknown:
            raise DatasetError(f"episode frames: missing {missing}, unknown {unknown}")
        lengths = {k: len(frames[k]) for k in expected}
        if len(set(lengths.values())) != 1 or not next(iter(lengths.values())):
            raise DatasetError(f"episode frames have unequal or zero lengths: {lengths}")
        for key in expected:
            feature = self.features[key]
            values = frames[key]
            if feature["dtype"] == "video" and (
                np.asarray(values).dtype != np.uint8 or list(values.shape[1:]) != feature["shape"]
            ):
                raise DatasetError(
                    f"episode frames: video {key!r} is {values.dtype} {list(values.shape[1:])}, "
                    f"expected uint8 {feature['shape']}"
                )
            fmt.check_feature(values, key, feature, "episode frames")
        return next(iter(lengths.values()))

    def _write_info(self) -> None:
        n = len(self.episodes)
        info = {
            "codebase_version": fmt.CODEBASE_VERSION,
            "robot_type": self.robot_type,
            "total_episodes": n,
            "total_frames": self.total_frames,
            "total_tasks": len(self.tasks),
            "chunks_size": fmt.CHUNKS_SIZE,
            "data_files_size_in_mb": fmt.DATA_FILES_SIZE_IN_MB,
            "video_files_size_in_mb": fmt.VIDEO_FILES_SIZE_IN_MB,
            "fps": self.fps,
            "splits": {"train": f"0:{n}"},
            "data_path": fmt.DATA_PATH,
            "video_path": fmt.VIDEO_PATH if self.videos else None,
            "features": self.features,
        }
        if self._stats is not None:
            stats = {k: {s: v.tolist() for s, v in part.items()} for k, part in self._stats.items()}
            fmt.write_json(self.root / fmt.STATS_PATH, stats)
        fmt.write_json(self.root / fmt.INFO_PATH, info)

    def _fold(self, stats: dict[str, dict[str, np.ndarray]]) -> None:
        if self._stats is None:
            self._stats = stats
        else:
            self._stats = {k: fmt.aggregate_stats([self._stats[k], stats[k]]) for k in stats}


def _row_stats(row: dict, features: dict) -> dict[str, dict[str, np.ndarray]]:
    try:
        return {
            key: {s: np.asarray(row[f"stats/{key}/{s}"], dtype=float) for s in fmt.STATS}
            for key in features
        }
    except KeyError as missing:
        raise DatasetError(f"episode {row.get('episode_index')}: no statistic {missing}") from None


def resumable_features(
    root: Path, features: dict[str, dict], optional: Iterable[str]
) -> dict[str, dict]:
    """``features`` less those of ``optional`` that a dataset already at ``root`` lacks: a
    collection begun before they were recorded goes on without them."""
    info = root / fmt.INFO_PATH
    if not info.exists():
        return features
    had = fmt.read_json(info).get("features") or {}
    return {k: v for k, v in features.items() if k in had or k not in set(optional)}
