"""Success/failure labels and the training transitions built on them.

Every step of an episode carries its outcome, ``r_t = +1`` (success) or ``-1``
(failure), and the paper's short-horizon label ``y_t^(H) = 1`` when one of the next
``H`` states ``x_{t+1} .. x_{t+H}`` is a failure state. A failure is irreversible, so
every frame from the failure frame ``f`` on is a failure state and ``y_t^(H) = 1``
exactly when ``t >= f - H``. A failed episode without a known failure frame is taken
to fail at its last frame.

Outcomes come from the episode metadata or, for datasets recorded elsewhere, from a
labels file: CSV or JSON in the shapes :func:`load_labels` lists.
"""

from __future__ import annotations

import csv
import json
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from teleguide.errors import ConfigError, DatasetError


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
        raise ConfigError(f"the failure horizon H must be >= 1 frame; got {horizon}")
    y = np.zeros(length, dtype=np.float32)
    if failure_frame is None or length == 0:
        return y
    f = min(max(int(failure_frame), 0), length - 1)
    y[max(f - horizon, 0) :] = 1.0
    return y


# The JSON shapes load_labels accepts, as its errors show them.
JSON_SHAPES = (
    '{"episodes": {"<index>": {"success": true|false, "failure_frame": <int>|null}}} or '
    '{"<index>": "success"|"failure"} or '
    '[{"episode_index": <int>, "success": true|false, "failure_frame": <int>|null}]'
)


def load_labels(path: Path | str) -> dict[int, Label]:
    """Outcomes from a file, for datasets recorded elsewhere.

    An episode's outcome is ``outcome`` (``success``/``failure``, or 1/0, true/false)
    or ``success`` (true/false or 1/0); given both, they must agree. ``failure_frame``
    is optional (empty, null or -1 when unknown) and ignored for a success.

    CSV: a header with ``episode_index``, ``outcome`` or ``success``, and optionally
    ``failure_frame``. JSON: episode index -> entry, either bare or under a top-level
    ``"episodes"`` key, or a list of entries each with its ``episode_index``; an entry
    is an outcome (``"success"``, ``true``, 1...) or an object of the fields above.
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: labels file is missing")
    text = path.read_text(encoding="utf-8-sig")  # spreadsheets write a byte-order mark
    entries = (
        _json_entries(path, text) if path.suffix.lower() == ".json" else _csv_entries(path, text)
    )
    labels: dict[int, Label] = {}
    for index, entry in entries:
        index = _index(path, index)
        if index in labels:
            raise DatasetError(f"{path}: episode {index} is labelled twice")
        labels[index] = _label(path, index, entry)
    return labels


def _json_entries(path: Path, text: str) -> list[tuple[int, dict]]:
    """(index, entry) pairs of any accepted JSON shape; a bare outcome becomes an entry."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as error:
        raise DatasetError(f"{path}: not valid JSON ({error})") from None
    if isinstance(data, dict) and "episodes" in data:
        data = data["episodes"]
    if isinstance(data, dict):
        pairs = list(data.items())
    elif isinstance(data, list) and all(isinstance(e, dict) and "episode_index" in e for e in data):
        pairs = [(e["episode_index"], e) for e in data]
    else:
        raise DatasetError(f"{path}: expected {JSON_SHAPES}")
    entries = []
    for key, value in pairs:
        index = _index(path, key)  # before the entry: a stray top-level key says so
        if isinstance(value, dict) and ("success" in value or "outcome" in value):
            entries.append((index, value))
        elif isinstance(value, (str, bool, int)):
            entries.append((index, {"outcome": value}))
        else:
            raise DatasetError(f"{path}: episode {index}: {value!r}; expected {JSON_SHAPES}")
    return entries


def _csv_entries(path: Path, text: str) -> list[tuple[object, dict]]:
    reader = csv.DictReader(text.splitlines(), skipinitialspace=True)
    columns = set(reader.fieldnames or ())
    if "episode_index" not in columns or not columns & {"outcome", "success"}:
        raise DatasetError(
            f"{path}: CSV needs the columns episode_index and outcome (or success), "
            "and optionally failure_frame"
        )
    return [(row["episode_index"], row) for row in reader]


def _index(path: Path, value: object) -> int:
    try:
        return int(str(value).strip())  # via str: no 1.5 -> 1, no True -> 1
    except ValueError:
        shapes = f"; expected {JSON_SHAPES}" if path.suffix.lower() == ".json" else ""
        raise DatasetError(f"{path}: episode index {value!r} is not an integer{shapes}") from None


def _truth(value: object, yes: str, no: str) -> bool | None:
    """A bool, 0/1, or (any case) ``yes``/``no``/true/false/1/0; None when absent."""
    if value is None or value == "":
        return None
    if isinstance(value, bool):
        return value
    text = str(value).strip().lower()
    if text in (yes, "true", "1"):
        return True
    if text in (no, "false", "0"):
        return False
    raise ValueError(value)


def _label(path: Path, index: int, entry: dict) -> Label:
    where = f"{path}: episode {index}"
    try:
        outcome = _truth(entry.get("outcome"), "success", "failure")
    except ValueError:
        raise DatasetError(
            f"{where}: outcome {entry['outcome']!r} is not success/failure"
        ) from None
    try:
        success = _truth(entry.get("success"), "true", "false")
    except ValueError:
        raise DatasetError(f"{where}: success {entry['success']!r} is not true/false") from None
    if outcome is not None and success is not None and outcome != success:
        raise DatasetError(
            f"{where}: success {entry['success']!r} contradicts outcome {entry['outcome']!r}"
        )
    success = outcome if success is None else success
    if success is None:
        raise DatasetError(f"{where}: no outcome")
    frame = entry.get("failure_frame")
    if frame in (None, "", -1, "-1") or success:
        return Label(success, None)
    try:
        return Label(success, int(str(frame).strip()))
    except ValueError:
        raise DatasetError(f"{where}: failure frame {frame!r} is not an integer") from None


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
