"""Paired comparison of methods from an evaluation's ``trials.jsonl``.

Trial ``i`` of a task meets the same operator and initial state under every method, so
two methods can be compared trial by trial: which trials only one of them completed
(rescued or lost), and the time difference over the trials both completed. The mean time
over successes alone is biased when success rates differ: a method that rescues slow
trials looks slower.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from teleguide.errors import DatasetError


@dataclass(frozen=True)
class PairedRow:
    """One method against the reference on one task."""

    task: str
    method: str
    trials: int  # trials both methods ran
    successes: int
    reference_successes: int
    time_mean_s: float  # over this method's successes (NaN for none)
    reference_time_mean_s: float
    paired_time_s: float  # mean (method - reference) over trials both completed (NaN: none)
    rescued: int  # completed by this method only
    lost: int  # completed by the reference only
    mean_g: float


def read_trials(path: Path | str) -> list[dict]:
    """The records of ``trials.jsonl`` (or of the folder holding it). A run resumed with
    other settings appends to the same file: the last record of a (task, method, trial,
    seed) wins, and a last line cut short by a killed run is skipped, as ``evaluate``
    skips it; any other unreadable line is an error."""
    path = Path(path)
    log = path / "trials.jsonl" if path.is_dir() else path
    if not log.is_file():
        raise DatasetError(f"{log}: file is missing")
    lines = log.read_text().splitlines()
    latest: dict[tuple[str, str, int, int], dict] = {}
    for number, line in enumerate(lines, start=1):
        try:
            record = json.loads(line)
            key = (record["task"], record["method"], int(record["trial"]), int(record["seed"]))
        except (json.JSONDecodeError, KeyError, TypeError, ValueError):
            if number == len(lines):
                continue
            raise DatasetError(f"{log}: line {number} is not a trial record") from None
        latest[key] = record
    return list(latest.values())


def _mean(values: list[float]) -> float:
    return float(np.mean(values)) if values else float("nan")


def paired_rows(trials: list[dict], reference: str = "factr") -> list[PairedRow]:
    """Every (task, method other than ``reference``) against ``reference``, on the trial
    indices (and seeds) both ran."""
    # Paired on the trial index and its seed: the same operator and initial state.
    by_key = {(r["task"], r["method"], (int(r["trial"]), int(r["seed"]))): r for r in trials}
    rows = []
    tasks = dict.fromkeys(r["task"] for r in trials)
    for task in tasks:
        methods = dict.fromkeys(r["method"] for r in trials if r["task"] == task)
        for method in methods:
            if method == reference:
                continue
            pairs = [
                (by_key[task, method, i], by_key[task, reference, i])
                for (t, m, i) in by_key
                if (t, m) == (task, method) and (task, reference, i) in by_key
            ]
            if not pairs:
                continue
            both = [a["time_s"] - b["time_s"] for a, b in pairs if a["success"] and b["success"]]
            rows.append(
                PairedRow(
                    task=task,
                    method=method,
                    trials=len(pairs),
                    successes=sum(a["success"] for a, _ in pairs),
                    reference_successes=sum(b["success"] for _, b in pairs),
                    time_mean_s=_mean([a["time_s"] for a, _ in pairs if a["success"]]),
                    reference_time_mean_s=_mean([b["time_s"] for _, b in pairs if b["success"]]),
                    paired_time_s=_mean(both),
                    rescued=sum(a["success"] and not b["success"] for a, b in pairs),
                    lost=sum(b["success"] and not a["success"] for a, b in pairs),
                    mean_g=_mean([a["mean_g"] for a, _ in pairs]),
                )
            )
    return rows


def paired_table(rows: list[PairedRow], reference: str = "factr") -> str:
    """The rows as a Markdown table."""
    lines = [
        f"| task | method | {reference} | method | paired time | rescued / lost | mean g |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r.task} | {r.method} | {r.reference_successes}/{r.trials}, "
            f"{r.reference_time_mean_s:.2f} s | {r.successes}/{r.trials}, {r.time_mean_s:.2f} s "
            f"| {r.paired_time_s:+.2f} s | {r.rescued} / {r.lost} | {r.mean_g:.2f} |"
        )
    return "\n".join(lines)
