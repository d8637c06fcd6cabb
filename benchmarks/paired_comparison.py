"""Paired comparison of an evaluation's methods against a reference (``factr`` by default):
success, mean time, the time difference over trials both completed, and the trials only
one of them completed. Reads ``trials.jsonl`` of a ``teleguide evaluate`` run.

    python benchmarks/paired_comparison.py runs/eval_400000 --reference factr
"""

from __future__ import annotations

import argparse
import sys

from teleguide.errors import TeleguideError
from teleguide.eval.paired import paired_rows, paired_table, read_trials


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("run", help="an evaluation folder (or its trials.jsonl)")
    parser.add_argument("--reference", default="factr")
    args = parser.parse_args()
    try:
        rows = paired_rows(read_trials(args.run), args.reference)
    except TeleguideError as error:
        print(f"error: {error}", file=sys.stderr)
        sys.exit(2)
    print(paired_table(rows, args.reference))


if __name__ == "__main__":
    main()
