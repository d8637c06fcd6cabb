"""Read and validate LeRobot v3 datasets, written by this project or by LeRobot.

Validation errors name the file and the feature or episode at fault: a missing
feature, a wrong shape, non-finite values, an episode without an outcome (unless a
labels file supplies it), a corrupt or truncated parquet file.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa

from teleguide.data import lerobot as fmt
from teleguide.data.labels import Label, load_labels
from teleguide.data.lerobot import DatasetError


def read_episode_metadata(root: Path) -> list[dict]:
    """Every row of ``meta/episodes``, sorted by episode index."""
    paths = sorted((Path(root) / "meta" / "episodes").glob("*/*.parquet"))
    if not paths:
        raise DatasetError(f"{root}: no episode metadata under meta/episodes")
    rows = []
    for path in paths:
        table = fmt.read_table(path)
        if "episode_index" not in table.column_names:
            raise DatasetError(f"{path}: no episode_index column")
        rows += table.to_pylist()
    rows.sort(key=lambda r: r["episode_index"])
    indices = [r["episode_index"] for r in rows]
    if len(set(indices)) != len(indices):
        raise DatasetError(f"{root}: episode indices repeat in meta/episodes")
    return rows


@dataclass
class Dataset:
    """A loaded dataset: ``info.json``, episode metadata, tasks and labels."""

    root: Path
    info: dict
    episodes: list[dict]  # metadata rows, sorted by episode index
    tasks: dict[int, str]
    labels: dict[int, Label]  # episode index -> outcome and failure frame
    _tables: dict[Path, pa.Table] = field(default_factory=dict, repr=False)
    _rows: dict[int, dict] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self._rows = {row["episode_index"]: row for row in self.episodes}

    @property
    def fps(self) -> int:
        """Frames per second."""
        return int(self.info["fps"])

    @property
    def features(self) -> dict[str, dict]:
        """Feature name -> dtype, shape and names (videos excluded)."""
        return {k: f for k, f in self.info["features"].items() if f["dtype"] != "video"}

    @property
    def num_frames(self) -> int:
        """Frames over all episodes."""
        return sum(int(e["length"]) for e in self.episodes)

    def episode(self, index: int) -> dict[str, np.ndarray]:
        """Every feature of one episode, as arrays of shape (T,) or (T, width)."""
        row = self.row(index)
        path = self.root / self.info["data_path"].format(
            chunk_index=row["data/chunk_index"], file_index=row["data/file_index"]
        )
        if path not in self._tables:
            self._tables = {path: fmt.read_table(path)}  # keep one file in memory
        table = self._tables[path]
        out = {}
        for name in self.features:
            if name not in table.column_names:
                raise DatasetError(f"{path}: feature {name!r} is missing")
            out[name] = fmt.to_numpy(table.column(name), name, str(path))
        mask = out["episode_index"] == index
        out = {k: v[mask] for k, v in out.items()}
        where = f"{path}, episode {index}"
        if len(out["episode_index"]) != int(row["length"]):
            raise DatasetError(
                f"{where}: {len(out['episode_index'])} frames, metadata says {row['length']}"
            )
        for name, feature in self.features.items():
            fmt.check_feature(out[name], name, feature, where)
        return out

    def row(self, index: int) -> dict:
        """Metadata of one episode."""
        if index not in self._rows:
            raise KeyError(f"no episode {index} in {self.root}")
        return self._rows[index]

    def validate(self) -> None:
        """Read every episode once: raises on the first problem found."""
        for row in self.episodes:
            self.episode(row["episode_index"])


def load_dataset(root: Path | str, labels: Path | str | None = None) -> Dataset:
    """Open a dataset, check its metadata, and attach every episode's outcome, from
    the episode metadata or from ``labels`` (a CSV or JSON file, see
    :func:`teleguide.data.labels.load_labels`), which takes precedence."""
    root = Path(root)
    info = fmt.read_json(root / fmt.INFO_PATH)
    version = str(info.get("codebase_version", ""))
    if not version.startswith("v3"):
        raise DatasetError(
            f"{root / fmt.INFO_PATH}: codebase_version {version!r}; this "
            "reader supports LeRobot v3 datasets"
        )
    for key in ("fps", "features", "data_path"):
        if key not in info:
            raise DatasetError(f"{root / fmt.INFO_PATH}: no {key!r}")
    episodes = read_episode_metadata(root)
    tasks = fmt.read_tasks(root) if (root / fmt.TASKS_PATH).exists() else {}
    given = load_labels(labels) if labels is not None else {}
    resolved = {}
    for row in episodes:
        index = row["episode_index"]
        if index in given:
            resolved[index] = given[index]
        elif row.get("outcome") in ("success", "failure"):
            frame = row.get("failure_frame")
            frame = None if frame is None or frame < 0 else int(frame)
            resolved[index] = Label(row["outcome"] == "success", frame)
        else:
            raise DatasetError(
                f"{root}: episode {index} has no outcome; give a labels file "
                "(episode index -> success/failure)"
            )
    return Dataset(root, info, episodes, tasks, resolved)
