"""Success/failure labels and the training transitions built on them.

Every step of an episode carries its outcome, ``r_t = +1`` (success) or ``-1``
(failure), and the paper's short-horizon label ``y_t^(H) = 1`` when one of the next
``H`` states ``x_{t+1} .. x_{t+H}`` is a failure state. A failure is irreversible, so
every frame from the failure frame ``f`` on is a failure state and ``y_t^(H) = 1``
exactly when ``t >= f - H``. A failed episode without a known failure frame is taken
to fail at its last frame.
"""

from __future__ import annotations

import csv
import json
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from teleguide.data.lerobot import DatasetError


@dataclass(frozen=True)
class Label:
    """Outcome of one episode."""

    success: bool
    failure_frame: int | None = None  # first irreversible event; None if unknown or none

    def failure_at(self, length: int) -> int | None:
        """The failure frame of an episode of ``length`` frames (its last frame when a
        failure's frame is unknown); None for a success."""
        if self.success:
            return None
        return length - 1 if self.failure_frame is None else self.failure_frame


def step_rewards(length: int, success: bool) -> np.ndarray:
    """``r_t``: the outcome broadcast to every step."""
    return np.full(length, 1.0 if success else -1.0, dtype=np.float32)


def failure_within(length: int, failure_frame: int | None, horizon: int) -> np.ndarray:
    """``y_t^(H)`` for every step of an episode: 1 from frame ``f - H`` on, all zero
    when ``failure_frame`` is None (a success). A failure frame beyond the episode is
    clipped to its last frame."""
    if horizon < 1:
        raise ValueError("the failure horizon H must be >= 1 frame")
    y = np.zeros(length, dtype=np.float32)
    if failure_frame is None or length == 0:
        return y
    f = min(max(int(failure_frame), 0), length - 1)
    y[max(f - horizon, 0) :] = 1.0
    return y


def load_labels(path: Path | str) -> dict[int, Label]:
    """Outcomes from a file, for datasets recorded elsewhere.

    CSV: a header with ``episode_index``, ``outcome`` (``success``/``failure``, or 1/0)
    and optionally ``failure_frame``. JSON: an object mapping episode index to an
    outcome string or to ``{"outcome": ..., "failure_frame": ...}``.
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: labels file is missing")
    text = path.read_text()
    entries: list[tuple[object, object, object]] = []
    if path.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as error:
            raise DatasetError(f"{path}: not valid JSON ({error})") from None
        if not isinstance(data, dict):
            raise DatasetError(f"{path}: expected an object of episode index -> outcome")
        for key, value in data.items():
            if isinstance(value, dict):
                entries.append((key, value.get("outcome"), value.get("failure_frame")))
            else:
                entries.append((key, value, None))
    else:
        reader = csv.DictReader(text.splitlines())
        if not reader.fieldnames or not {"episode_index", "outcome"} <= set(reader.fieldnames):
            raise DatasetError(f"{path}: CSV needs the columns episode_index and outcome")
        for row in reader:
            entries.append((row["episode_index"], row["outcome"], row.get("failure_frame")))
    return dict(_parse(path, *entry) for entry in entries)


def _parse(path: Path, index, outcome, frame) -> tuple[int, Label]:
    try:
        index = int(index)
    except (TypeError, ValueError):
        raise DatasetError(f"{path}: episode index {index!r} is not an integer") from None
    text = str(outcome).strip().lower()
    if text in ("success", "1", "true"):
        success = True
    elif text in ("failure", "0", "false"):
        success = False
    else:
        raise DatasetError(f"{path}: episode {index}: outcome {outcome!r} is not success/failure")
    if frame in (None, "", -1, "-1") or success:
        return index, Label(success, None)
    try:
        return index, Label(success, int(frame))
    except (TypeError, ValueError):
        raise DatasetError(f"{path}: episode {index}: failure frame {frame!r}") from None


def outcome_counts(episodes: list[tuple[bool, str, str]]) -> dict:
    """Successes, failures, failure causes (most common first) and outcomes by skill,
    from one ``(success, cause, skill)`` per episode."""
    causes = Counter(cause for success, cause, _ in episodes if not success)
    by_skill: dict[str, dict[str, int]] = {}
    for success, _, skill in episodes:
        entry = by_skill.setdefault(skill, {"successes": 0, "failures": 0})
        entry["successes" if success else "failures"] += 1
    successes = sum(success for success, _, _ in episodes)
    return {
        "successes": successes,
        "failures": len(episodes) - successes,
        "causes": dict(causes.most_common()),
        "by_skill": dict(sorted(by_skill.items())),
    }
