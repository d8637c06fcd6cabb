"""Success, attempts and completion time per task and method, paired against a reference.

Reads the trials of ``task_outcomes.py --json`` (one file, or a before and an after run
of the same trials). Per task and method: successes, mean attempts (1 + the recoverable
misses the operator retried), mean completion time over successes, and the paired time
difference to the reference method: the mean of (method - reference) over the trials,
same operator and initial state, that both completed, with their number. With two files
each cell reads "before -> after".

    .venv/bin/python benchmarks/method_times.py runs/hand2/after_outcomes.json \
        runs/pace/outcomes.json --reference factr
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict

from teleguide.eval.paired import paired_rows

Key = tuple[str, str, str, int]  # task, method, skill, seed


def _load(path: str) -> dict[Key, dict]:
    try:
        with open(path) as f:
            trials = json.load(f)
        return {(t["task"], t["method"], t["skill"], int(t["seed"])): t for t in trials}
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as error:
        sys.exit(f"error: {path}: not a task_outcomes.py --json file ({error})")


def cells(run: dict[Key, dict], reference: str) -> dict[tuple[str, str], dict[str, str]]:
    """Per (task, method): success, attempts, time and the paired difference, as text."""
    # The evaluation's paired comparison, on records keyed by (skill, seed): the same
    # operator and initial state under every method.
    trial_of = {k: i for i, k in enumerate(dict.fromkeys((k[2], k[3]) for k in run))}
    records = [
        {
            "task": k[0],
            "method": k[1],
            "trial": trial_of[k[2], k[3]],
            "seed": k[3],
            "success": t["cause"] == "success",
            "time_s": t["time"],
            "mean_g": 0.0,
        }
        for k, t in run.items()
    ]
    paired = {(r.task, r.method): r for r in paired_rows(records, reference)}
    groups: dict[tuple[str, str], list[Key]] = defaultdict(list)
    for key in run:
        groups[key[:2]].append(key)
    out = {}
    for (task, method), keys in groups.items():
        times = [run[k]["time"] for k in keys if run[k]["cause"] == "success"]
        attempts = [run[k].get("attempts", 1) for k in keys]
        row = paired.get((task, method))
        both = 0 if row is None else row.paired_trials  # trials both completed
        out[task, method] = {
            "success": f"{len(times)}/{len(keys)}",
            "attempts": f"{sum(attempts) / len(attempts):.2f}",
            "time": f"{sum(times) / len(times):.1f}" if times else "-",
            "paired": "-" if row is None or not both else f"{row.paired_time_s:+.1f} ({both})",
        }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("runs", nargs="+", help="one file, or before and after")
    parser.add_argument("--reference", default="factr")
    args = parser.parse_args()
    if len(args.runs) > 2:
        sys.exit("error: give one run, or a before and an after run")
    runs = [_load(path) for path in args.runs]
    if len(runs) == 2 and runs[0].keys() != runs[1].keys():
        sys.exit(f"error: {args.runs[0]} and {args.runs[1]} hold different trials")
    tables = [cells(run, args.reference) for run in runs]
    columns = ("success", "attempts", "time", "paired")
    titles = ("success", "mean attempts", "mean time (s)", f"paired vs {args.reference} (s, n)")
    print("| task | method | " + " | ".join(titles) + " |")
    print("|---|---|" + "---|" * len(columns))
    for task, method in tables[-1]:
        row = [" -> ".join(t[task, method][c] for t in tables) for c in columns]
        print(f"| {task} | {method} | " + " | ".join(row) + " |")


if __name__ == "__main__":
    main()
