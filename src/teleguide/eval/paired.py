"""Paired comparison of methods from an evaluation's trials (SPEC section 8).

Trial ``i`` of a task meets the same operator and initial state under every method, so
two methods can be compared trial by trial. The paper's mean time over successes alone is
biased when success rates differ: a method that rescues slow trials looks slower. So
each method is set against a reference (``factr``: the leader every assisted method
builds on) on the trials both ran, with statistics that count every trial:

- rescued and lost: the trials only the method, or only the reference, completed, with
  the one-sided exact McNemar p-value that the method rescues more than it loses;
- the restricted mean time to success up to a horizon (a failure counts as the horizon);
- success weighted by completion time (SCT) against the fastest success on each trial;
- the paired time difference over the trials both completed, and their number;
- and, for the paper's table, the mean and std of the time over each one's successes.

Each per task, and pooled over tasks (all pairs of all tasks together).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from teleguide.errors import DatasetError

REFERENCE = "factr"  # the leader law every assisted method adds its guidance to
# s: the paper's episode limit. The restricted mean time counts a trial unfinished by
# then as this long, so that a failure costs a method time instead of vanishing from its
# mean; the evaluation gives trials longer (EvalConfig.time_limit) to let retries finish.
HORIZON_S = 30.0
POOLED = "pooled"  # the task name of a row pooled over tasks

Trial = dict[str, Any]  # a record of trials.jsonl (TrialRecord as a dict)
# A method's trial, the reference's same trial, and the fastest success time on that
# trial among every method in the log (None when none succeeded).
Pair = tuple[Trial, Trial, float | None]


@dataclass(frozen=True)
class PairedRow:
    """One method against the reference, on one task or pooled over tasks."""

    task: str  # or POOLED
    method: str
    trials: int  # trials both methods ran
    successes: int
    reference_successes: int
    rescued: int  # completed by this method only
    lost: int  # completed by the reference only
    mcnemar_p: float  # one-sided exact: that this method rescues more than it loses
    rmst_s: float  # restricted mean time to success up to the horizon
    reference_rmst_s: float
    sct: float  # success weighted by completion time
    reference_sct: float
    paired_time_s: float  # mean (method - reference) over trials both completed (NaN: none)
    paired_trials: int  # trials both completed
    time_mean_s: float  # over this method's successes (NaN for none), as the paper's table
    time_std_s: float
    reference_time_mean_s: float
    reference_time_std_s: float
    mean_g: float
    mean_g_final: float  # mean intensity over the trials' last second (NaN: not recorded)
    # Paired difference in successes per trial, (rescued - lost) / trials, and its 95%
    # interval (Wald, for paired proportions; NaN without trials).
    success_diff: float = math.nan
    success_diff_low: float = math.nan
    success_diff_high: float = math.nan

    def statistics(self) -> dict[str, Any]:
        """The numbers, without the task and method they belong to (for results.json)."""
        return {k: v for k, v in asdict(self).items() if k not in ("task", "method")}


def read_trials(path: Path | str) -> list[Trial]:
    """The records of ``trials.jsonl`` (or of the folder holding it). A run resumed with
    other settings appends to the same file: the last record of a (task, method, trial,
    seed) wins, and a last line cut short by a killed run is skipped, as ``evaluate``
    skips it; any other unreadable line is an error."""
    path = Path(path)
    log = path / "trials.jsonl" if path.is_dir() else path
    if not log.is_file():
        raise DatasetError(f"{log}: file is missing")
    lines = log.read_text().splitlines()
    latest: dict[tuple[str, str, int, int], Trial] = {}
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


def mcnemar_one_sided(rescued: int, lost: int) -> float:
    """The exact one-sided McNemar p-value that a method rescues more trials than it
    loses: P(X >= rescued) for X ~ Binomial(rescued + lost, 1/2). Only the discordant
    pairs carry information on which method is better; under the null each is equally
    likely to fall either way. Exact in integers (the division is rounded once); 1.0
    when no pair is discordant."""
    if rescued < 0 or lost < 0:
        raise ValueError(f"counts must be >= 0; got {rescued}, {lost}")
    n = rescued + lost
    return sum(math.comb(n, k) for k in range(rescued, n + 1)) / 2**n


def capped_time(success: bool, time_s: float, horizon: float = HORIZON_S) -> float:
    """A trial's time to success restricted to ``horizon``: a failure, or a success after
    the horizon, counts as the horizon."""
    return min(time_s if success else horizon, horizon)


def restricted_mean_time(trials: list[Trial], horizon: float = HORIZON_S) -> float:
    """The restricted mean time to success up to ``horizon`` over ``trials`` (NaN for
    none): unlike the mean over successes it counts every trial, so a method cannot look
    faster by failing its slow trials."""
    return _mean([capped_time(t["success"], t["time_s"], horizon) for t in trials])


def sct_score(trial: Trial, fastest: float | None) -> float:
    """One trial's success weighted by completion time (Yokoyama et al. 2021):
    S * t_ref / max(t, t_ref), with t_ref the fastest success on this paired trial; 0 for
    a failure."""
    if not trial["success"] or fastest is None:
        return 0.0
    slowest = max(trial["time_s"], fastest)
    return fastest / slowest if slowest > 0 else 1.0


def _mean(values: list[float]) -> float:
    return float(np.mean(values)) if values else float("nan")


def _std(values: list[float]) -> float:
    return float(np.std(values)) if values else float("nan")


def _pairs(trials: list[Trial], reference: str) -> dict[tuple[str, str], list[Pair]]:
    """Per (task, method other than ``reference``): its trials paired with the
    reference's, in the order of ``trials``."""
    # Paired on the trial index and its seed: the same operator and initial state.
    by_key = {(r["task"], r["method"], int(r["trial"]), int(r["seed"])): r for r in trials}
    # SCT's t_ref: the fastest success on each paired trial among all methods in the log.
    fastest: dict[tuple[str, int, int], float] = {}
    for (task, _, i, seed), r in by_key.items():
        if r["success"]:
            key = (task, i, seed)
            fastest[key] = min(fastest.get(key, math.inf), r["time_s"])
    pairs: dict[tuple[str, str], list[Pair]] = {}
    for (task, method, i, seed), r in by_key.items():
        ref = by_key.get((task, reference, i, seed))
        if method != reference and ref is not None:
            pairs.setdefault((task, method), []).append((r, ref, fastest.get((task, i, seed))))
    return pairs


def _row(task: str, method: str, pairs: list[Pair], horizon: float) -> PairedRow:
    ours = [a for a, _, _ in pairs]
    refs = [b for _, b, _ in pairs]
    rescued = sum(a["success"] and not b["success"] for a, b, _ in pairs)
    lost = sum(b["success"] and not a["success"] for a, b, _ in pairs)
    both = [a["time_s"] - b["time_s"] for a, b, _ in pairs if a["success"] and b["success"]]
    times = [a["time_s"] for a in ours if a["success"]]
    ref_times = [b["time_s"] for b in refs if b["success"]]
    return PairedRow(
        task=task,
        method=method,
        trials=len(pairs),
        successes=len(times),
        reference_successes=len(ref_times),
        rescued=rescued,
        lost=lost,
        mcnemar_p=mcnemar_one_sided(rescued, lost),
        rmst_s=restricted_mean_time(ours, horizon),
        reference_rmst_s=restricted_mean_time(refs, horizon),
        sct=_mean([sct_score(a, t) for a, _, t in pairs]),
        reference_sct=_mean([sct_score(b, t) for _, b, t in pairs]),
        paired_time_s=_mean(both),
        paired_trials=len(both),
        time_mean_s=_mean(times),
        time_std_s=_std(times),
        reference_time_mean_s=_mean(ref_times),
        reference_time_std_s=_std(ref_times),
        mean_g=_mean([a["mean_g"] for a in ours]),
        mean_g_final=_mean([a.get("mean_g_final", math.nan) for a in ours]),
        **dict(zip(("success_diff", "success_diff_low", "success_diff_high"),
                   paired_difference(rescued, lost, len(pairs)), strict=True)),
    )  # fmt: skip


def paired_difference(rescued: int, lost: int, trials: int) -> tuple[float, float, float]:
    """The paired difference in success rate, ``(rescued - lost) / trials``, with its 95%
    Wald interval for paired proportions, ``SE = sqrt(b + c - (b - c)^2 / n) / n``, kept
    inside [-1, 1]."""
    if trials == 0:
        return math.nan, math.nan, math.nan
    diff = (rescued - lost) / trials
    se = math.sqrt(max(rescued + lost - (rescued - lost) ** 2 / trials, 0.0)) / trials
    return diff, max(diff - 1.96 * se, -1.0), min(diff + 1.96 * se, 1.0)


def paired_rows(
    trials: list[Trial], reference: str = REFERENCE, horizon: float = HORIZON_S
) -> list[PairedRow]:
    """Every (task, method other than ``reference``) against ``reference``, on the trial
    indices (and seeds) both ran.

    SCT's reference time on a trial is the fastest success among all methods in
    ``trials``, so SCT depends on which methods ran together: adding a faster method
    lowers every other method's SCT."""
    return [_row(t, m, p, horizon) for (t, m), p in _pairs(trials, reference).items()]


def pooled_rows(
    trials: list[Trial], reference: str = REFERENCE, horizon: float = HORIZON_S
) -> list[PairedRow]:
    """Each method other than ``reference`` against it over all tasks' pairs together
    (task ``POOLED``): McNemar on the pooled counts, the means over all pooled trials, the
    paired time over all pooled pairs both completed. SCT depends on which methods ran
    together, as in :func:`paired_rows`."""
    pooled: dict[str, list[Pair]] = {}
    for (_, method), pairs in _pairs(trials, reference).items():
        pooled.setdefault(method, []).extend(pairs)
    return [_row(POOLED, m, p, horizon) for m, p in pooled.items()]


def paired_summary(
    trials: list[Trial], reference: str = REFERENCE, horizon: float = HORIZON_S
) -> dict[str, Any]:
    """results.json's ``"paired"`` entry: the reference, the horizon, every statistic per
    task and method and pooled per method."""
    tasks: dict[str, dict[str, Any]] = {}
    for row in paired_rows(trials, reference, horizon):
        tasks.setdefault(row.task, {})[row.method] = row.statistics()
    pooled = {r.method: r.statistics() for r in pooled_rows(trials, reference, horizon)}
    return {"reference": reference, "horizon_s": horizon, "tasks": tasks, "pooled": pooled}


def _p(value: float) -> str:
    return f"{value:.1e}" if value < 0.001 else f"{value:.3f}"


def _time(mean: float, std: float) -> str:
    return "-" if math.isnan(mean) else f"{mean:.1f} ± {std:.1f}"


def statistics_table(rows: list[PairedRow], reference: str = REFERENCE) -> str:
    """Every statistic of the rows as a Markdown table, each cell reading
    "reference / method" where it has both (the report's table)."""
    lines = [
        f"| task | method | successes {reference} / method | rescued / lost | McNemar p | "
        "success difference [95%] | "
        f"RMST (s) {reference} / method | SCT {reference} / method | paired time (s, n) | "
        f"time over successes (s) {reference} / method | mean g | g, last second |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        paired = "-" if not r.paired_trials else f"{r.paired_time_s:+.2f} ({r.paired_trials})"
        lines.append(
            f"| {r.task} | {r.method} | {r.reference_successes}/{r.trials} / "
            f"{r.successes}/{r.trials} | {r.rescued} / {r.lost} | {_p(r.mcnemar_p)} | "
            f"{r.success_diff:+.2f} [{r.success_diff_low:+.2f}, {r.success_diff_high:+.2f}] | "
            f"{r.reference_rmst_s:.1f} / {r.rmst_s:.1f} | {r.reference_sct:.2f} / {r.sct:.2f} | "
            f"{paired} | {_time(r.reference_time_mean_s, r.reference_time_std_s)} / "
            f"{_time(r.time_mean_s, r.time_std_s)} | {r.mean_g:.2f} | {r.mean_g_final:.2f} |"
        )
    return "\n".join(lines)
