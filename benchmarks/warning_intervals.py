"""How sure the warning's held-out figures are: a bootstrap over episodes.

Each model's configured risk (refitted as in training, on its calibration episodes) and
the logistic reference are scored on the model's held-out episodes; for a model trained
with ``--folds``, on every episode, each by the critic of the fold that held it out
(``metrics.json``'s ``cross_validated`` block). The failed and the successful episodes
are then resampled with replacement, each group apart (2000 draws, seed 0,
:func:`teleguide.learn.folds.bootstrap`), and every figure recomputed: the time-matched
AUROC of both and their difference, the risk's median lead and false-alarm rate.
Thresholds stay as fitted. The next column is the share of draws that meet all four targets
of the warning issue (time-matched AUROC >= 0.85 and above the reference's, median lead
>= 0.5 s, false alarms <= 0.10): how often a held-out split of this size would show them.
A draw in which a figure is undefined (no time-matched pair) counts as not meeting them;
the last column says how many there were.

    python benchmarks/warning_intervals.py runs/warn/models/peg_insert runs/warn/models/cup_handover
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from teleguide.learn.folds import FIGURES, HeldOutRisks, bootstrap
from teleguide.learn.score import fold_risks, held_out_risks, load_trained

TARGETS = {"auroc": 0.85, "lead_s": 0.5, "false_alarms": 0.10}
COLUMNS = {  # the table's figures, as named in teleguide.learn.folds.FIGURES
    "time_matched_auroc": "time-matched AUROC",
    "logistic_auroc": "logistic",
    "difference_to_logistic": "difference",
    "lead_time_median_s": "median lead (s)",
    "false_alarm_rate": "false alarms",
}


def intervals(held: HeldOutRisks, horizon: int, fps: float, seed: int = 0) -> dict:
    """Each figure of :data:`COLUMNS` as (value, 2.5th and 97.5th percentile of the
    draws), and ``meets_all`` as (share of draws meeting every target, undefined draws)."""
    observed, draws = bootstrap(held, horizon, fps, seed=seed)
    column = {name: k for k, name in enumerate(FIGURES)}
    low, high = np.nanpercentile(draws, [2.5, 97.5], axis=0)
    out = {n: (observed[n], float(low[column[n]]), float(high[column[n]])) for n in COLUMNS}
    targets = [column[n] for n in COLUMNS if n != "logistic_auroc"]  # what the targets read
    undefined = np.isnan(draws[:, targets]).any(axis=1)
    meets = (
        ~undefined
        & (draws[:, column["time_matched_auroc"]] >= TARGETS["auroc"])
        & (draws[:, column["difference_to_logistic"]] > 0)
        & (draws[:, column["lead_time_median_s"]] >= TARGETS["lead_s"])
        & (draws[:, column["false_alarm_rate"]] <= TARGETS["false_alarms"])
    )
    out["meets_all"] = (float(meets.mean()), float(undefined.sum()))
    return out


def model_intervals(model_dir: Path) -> tuple[str, dict]:
    """What :func:`intervals` says of one model: pooled over its folds where it has
    them, else on its held-out split; and which of the two it was."""
    trained = load_trained(model_dir)
    pooled = fold_risks(model_dir)
    held = held_out_risks(model_dir) if pooled is None else pooled
    scope = "held-out split" if pooled is None else "every episode, folds pooled"
    return scope, intervals(held, trained.config.horizon, trained.dataset.fps)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("models", nargs="+", type=Path, help="checkpoint folders")
    args = parser.parse_args()
    print(
        "| model | episodes scored | "
        + " | ".join(COLUMNS.values())
        + " | draws meeting all four | undefined draws |"
    )
    print("|---|---|" + "---|" * (len(COLUMNS) + 2))
    for model_dir in args.models:
        scope, figures = model_intervals(model_dir)
        cells = [f"{v:.2f} [{lo:.2f}, {hi:.2f}]" for v, lo, hi in (figures[n] for n in COLUMNS)]
        share, undefined = figures["meets_all"]
        print(
            f"| {model_dir.name} | {scope} | {' | '.join(cells)} | {share:.2f} | {undefined:.0f} |"
        )


if __name__ == "__main__":
    main()
