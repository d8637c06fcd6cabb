"""The failure warning's figures from trained models' ``metrics.json``: for each model,
every risk choice and both references (time alone, logistic) with every metric, as a
Markdown table.

    python benchmarks/warning_table.py runs/models/peg_insert runs/models/cup_handover
    python benchmarks/warning_table.py runs/models/* --scores combined combined_uncertain

References are named ``ref:time_alone`` and ``ref:logistic``. A model trained with
``--folds`` has a last row, ``cv``: its configured risk over every episode, each scored by
the critic of the fold that held it out (``metrics.json``'s ``cross_validated``; no frame
AUROC there).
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


def table(models: list[Path], only: list[str] | None = None) -> str:
    """One row per model and score (all, or those named in ``only``, in that order); the
    configured risk is marked with a star."""
    head = "| model | held-out / failed | score | " + " | ".join(m[1] for m in METRICS) + " |"
    lines = [head, "|---|---|---|" + "---|" * len(METRICS)]
    for model in models:
        path = model / "metrics.json"
        if not path.is_file():
            raise SystemExit(f"error: {path}: file is missing")
        m = json.loads(path.read_text())
        scores = {**m["risks"], **{f"ref:{k}": v for k, v in m["references"].items()}}
        for name in only or list(scores):
            if name == "cv":
                continue  # the cross-validated row, below
            if name not in scores:
                raise SystemExit(f"error: {path} has no score {name!r}; it has {sorted(scores)}")
            entry = scores[name]
            star = " *" if name == m["risk"] else ""
            cells = " | ".join(_cell(entry.get(key), digits) for key, _, digits in METRICS)
            lines.append(
                f"| {model.name} | {m['heldout_episodes']} / {m['heldout_failures']} "
                f"| {name}{star} | {cells} |"
            )
        pooled = m.get("cross_validated")
        if pooled is not None and (only is None or "cv" in only):
            cells = " | ".join(_cell(pooled.get(key), digits) for key, _, digits in METRICS)
            lines.append(
                f"| {model.name} | {pooled['episodes']} / {pooled['failures']} "
                f"| cv: {pooled['risk']}, {pooled['folds']} folds | {cells} |"
            )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("models", nargs="+", type=Path, help="checkpoint folders")
    parser.add_argument("--scores", nargs="+", help="only these rows, in this order")
    args = parser.parse_args()
    print(table(args.models, args.scores))
    sys.stdout.flush()


if __name__ == "__main__":
    main()
