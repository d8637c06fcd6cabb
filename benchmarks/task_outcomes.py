"""Outcomes per task, method and operator skill: success rate and failure causes.

Every (method, skill) pair of a task runs the same seeds, so methods meet the same
operators and initial states. Prints a Markdown table, then the emergency stops of
each method (force feedback should cut them, as the paper finds).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import asdict

from teleguide.diagnostics.compare import compare, estops_by_method, outcome_table
from teleguide.errors import TeleguideError, check_name
from teleguide.sim.operator import SKILLS
from teleguide.sim.tasks import TASKS
from teleguide.strict_json import dumps
from teleguide.teleop.registry import BASELINES


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    parser.add_argument("--methods", nargs="+", default=["factr"])
    parser.add_argument("--skills", nargs="+", default=["expert", "novice"])
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--seed", type=int, default=10_000)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--json", default="", help="also write every trial here")
    parser.add_argument(
        "--time-limit",
        type=float,
        default=None,
        help="s per episode (default: the task's 30 s, as in data collection)",
    )
    args = parser.parse_args()
    try:  # names are checked here, not in a worker process
        for task in args.tasks:
            check_name("task", task, TASKS)
        for method in args.methods:
            check_name("method", method, BASELINES)
        for skill in args.skills:
            check_name("skill", skill, SKILLS)
    except TeleguideError as error:
        print(f"error: {error}", file=sys.stderr)
        sys.exit(2)
    results = compare(
        tasks=args.tasks,
        methods=args.methods,
        skills=args.skills,
        trials=args.episodes,
        seed=args.seed,
        workers=args.workers,
        time_limit=args.time_limit,
    )
    print(outcome_table(results))
    stops = estops_by_method(results)
    print("\nemergency stops: " + ", ".join(f"{m} {n}" for m, n in stops.items()))
    if args.json:
        with open(args.json, "w") as f:
            f.write(dumps([asdict(r) for r in results], indent=1))


if __name__ == "__main__":
    main()
