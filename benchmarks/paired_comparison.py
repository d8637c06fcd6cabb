"""Paired comparison of an evaluation's methods against a reference (``factr`` by default),
per task and pooled: success, the trials only one of them completed with the one-sided
McNemar p-value, the restricted mean time to success, success weighted by completion
time, the time difference over trials both completed and the mean time over successes
(the table of the evaluation's report.md). Reads ``trials.jsonl`` of a ``teleguide
evaluate`` run.

    python benchmarks/paired_comparison.py runs/eval_400000 --reference factr
"""

from __future__ import annotations

import argparse
import sys

from teleguide.errors import TeleguideError
from teleguide.eval.paired import paired_rows, pooled_rows, read_trials, statistics_table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("run", help="an evaluation folder (or its trials.jsonl)")
    parser.add_argument("--reference", default="factr")
    args = parser.parse_args()
    try:
        trials = read_trials(args.run)
        rows = paired_rows(trials, args.reference) + pooled_rows(trials, args.reference)
    except TeleguideError as error:
        print(f"error: {error}", file=sys.stderr)
        sys.exit(2)
    print(statistics_table(rows, args.reference))


if __name__ == "__main__":
    main()
