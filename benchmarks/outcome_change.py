"""Before and after: two runs of ``task_outcomes.py --json`` side by side, trial by trial.

Both files must hold the same (task, method, skill, seed) trials. Prints, per task and
method, the successes of each skill before -> after, the e-stops, and how many trials
changed outcome; then the methods' totals. The runs are paired: trial ``i`` of a cell
met the same operator and initial state in both, so "changed" counts what the change
itself did to those trials.

    .venv/bin/python benchmarks/outcome_change.py runs/hand/before_outcomes.json \
        runs/hand/after_outcomes.json
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict


def _load(path: str) -> dict[tuple[str, str, str, int], dict]:
    with open(path) as f:
        return {(t["task"], t["method"], t["skill"], t["seed"]): t for t in json.load(f)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("before")
    parser.add_argument("after")
    args = parser.parse_args()
    before, after = _load(args.before), _load(args.after)
    if before.keys() != after.keys():
        sys.exit(f"error: {args.before} and {args.after} hold different trials")
    tasks = list(dict.fromkeys(k[0] for k in before))
    methods = list(dict.fromkeys(k[1] for k in before))
    skills = list(dict.fromkeys(k[2] for k in before))
    header = " | ".join(f"{s} success" for s in skills)
    print(f"| task | method | {header} | e-stops | changed |")
    print("|---|---|" + "---|" * len(skills) + "---|---|")
    totals: dict[str, list[int]] = defaultdict(lambda: [0, 0, 0, 0, 0])
    for task in tasks:
        for method in methods:
            cells, stops, changed = [], [0, 0], 0
            for skill in skills:
                keys = [k for k in before if k[:3] == (task, method, skill)]
                won = [sum(run[k]["cause"] == "success" for k in keys) for run in (before, after)]
                cells.append(f"{won[0]} -> {won[1]} / {len(keys)}")
                for i, run in enumerate((before, after)):
                    stops[i] += sum(run[k]["cause"].startswith("estop") for k in keys)
                changed += sum(
                    (before[k]["cause"] == "success") != (after[k]["cause"] == "success")
                    for k in keys
                )
                totals[method][0] += won[0]
                totals[method][1] += won[1]
                totals[method][4] += len(keys)
            totals[method][2] += stops[0]
            totals[method][3] += stops[1]
            print(
                f"| {task} | {method} | {' | '.join(cells)} | {stops[0]} -> {stops[1]} | "
                f"{changed} |"
            )
    print("\n| method | successes | e-stops |")
    print("|---|---|---|")
    for method, (won_b, won_a, stop_b, stop_a, n) in totals.items():
        print(f"| {method} | {won_b} -> {won_a} / {n} | {stop_b} -> {stop_a} |")


if __name__ == "__main__":
    main()
