"""The failure warning's figures from trained models' ``metrics.json``: for each model,
every risk choice and both references (time alone, logistic) with every metric, as a
Markdown table.

    python benchmarks/warning_table.py runs/models/peg_insert runs/models/cup_handover
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

METRICS = (
    ("time_matched_auroc", "time-matched AUROC", 3),
    ("early_auroc_0_5s", "early AUROC 0.5 s", 3),
    ("early_auroc_1s", "early AUROC 1 s", 3),
    ("auroc", "frame AUROC", 3),
    ("lead_time_median_s", "lead (s)", 2),
    ("false_alarm_rate", "false alarms", 2),
)


def _cell(value: float | None, digits: int) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def table(models: list[Path]) -> str:
    """One row per model and score; the configured risk is marked with a star."""
    head = "| model | held-out / failed | score | " + " | ".join(m[1] for m in METRICS) + " |"
    lines = [head, "|---|---|---|" + "---|" * len(METRICS)]
    for model in models:
        path = model / "metrics.json"
        if not path.is_file():
            raise SystemExit(f"error: {path}: file is missing")
        m = json.loads(path.read_text())
        scores = {**m["risks"], **{f"ref: {k}": v for k, v in m["references"].items()}}
        for name, entry in scores.items():
            star = " *" if name == m["risk"] else ""
            cells = " | ".join(_cell(entry.get(key), digits) for key, _, digits in METRICS)
            lines.append(
                f"| {model.name} | {m['heldout_episodes']} / {m['heldout_failures']} "
                f"| {name}{star} | {cells} |"
            )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("models", nargs="+", type=Path, help="checkpoint folders")
    args = parser.parse_args()
    print(table(args.models))
    sys.stdout.flush()


if __name__ == "__main__":
    main()
