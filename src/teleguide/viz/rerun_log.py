"""``teleguide replay DATASET --episode K --out K.rrd``: one recorded episode as a rerun
recording, written headless (:mod:`teleguide.data.recording` logs it).

The episode has no prefix: its entities are ``left/follower/joint1``, ``events`` and so
on, on the ``time`` timeline from the dataset's ``timestamp``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from teleguide.data.reader import Dataset, load_dataset
from teleguide.data.recording import (
    TIMELINE,
    EpisodeOutcome,
    Recording,
    camera_frames,
    require_rerun,
    scalar_entities,
)
from teleguide.errors import DatasetError

__all__ = ["TIMELINE", "check_episode", "replay", "scalar_entities"]


def replay(dataset_dir: Path | str, episode: int, out_rrd: Path | str) -> Path:
    """Log episode ``episode`` of the dataset at ``dataset_dir`` to the file ``out_rrd``
    (no viewer is spawned); returns the file's path."""
    require_rerun()  # refuse before reading anything when the extra is missing
    dataset = load_dataset(dataset_dir)  # an unreadable one: a DatasetError naming the file
    check_episode(dataset, episode)
    columns = dataset.episode(episode)
    length = int(dataset.row(episode)["length"])
    if "timestamp" not in columns:
        columns = {**columns, "timestamp": np.arange(length) / dataset.fps}
    keys = [k for k in dataset.videos if dataset.locates(episode, k)]
    images = camera_frames(dataset.video_frames(episode, keys)) if keys else {}
    label, row = dataset.labels[episode], dataset.row(episode)
    outcome = EpisodeOutcome(label.success, str(row.get("cause", "")), label.failure_frame)
    out = Path(out_rrd)
    with Recording(out, f"{dataset.root.name}-episode-{episode}") as recording:
        recording.log_episode("", columns, dataset.features, outcome, images)
    return out


def check_episode(dataset: Dataset, episode: int) -> None:
    """Refuse an episode the dataset does not have, naming the ones it has."""
    if episode not in {int(e["episode_index"]) for e in dataset.episodes}:
        shown = sorted(int(e["episode_index"]) for e in dataset.episodes)
        span = f"{shown[0]}..{shown[-1]}" if shown else "none"
        raise DatasetError(f"{dataset.root}: no episode {episode}; it has episodes {span}")
