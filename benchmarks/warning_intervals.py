"""How sure the warning's held-out figures are: a bootstrap over episodes.

Each model's configured risk (its ``risk.json``, threshold included) and the logistic
reference (trained and thresholded as ``metrics.json``'s is) are scored on the model's
held-out episodes; the failed and the successful episodes are then resampled with
replacement, each group apart (2000 draws, seed 0), and every figure recomputed: the
time-matched AUROC of both and their difference, the median lead and the false-alarm
rate. Thresholds stay as fitted (they come from the calibration episodes, not these).
The last column is the share of draws that meet all four targets of the warning issue
(time-matched AUROC >= 0.85 and above the reference's, median lead >= 0.5 s, false
alarms <= 0.10): how often a held-out split of this size would show them.

    python benchmarks/warning_intervals.py runs/warn/models/peg_insert runs/warn/models/cup_handover
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np

from teleguide.learn import heldout
from teleguide.learn.metrics import (
    lead_time,
    longest_warning,
    threshold_for_false_alarms,
    time_matched_pairs,
)
from teleguide.learn.score import load_trained

DRAWS = 2000
TARGETS = {"auroc": 0.85, "lead_s": 0.5, "false_alarms": 0.10}


def held_out_risks(model_dir: Path) -> tuple[dict, list[int | None], float, int]:
    """``{"risk": (smoothed risks, threshold), "logistic": (...)}`` on the model's
    held-out episodes, their failure frames, the fps and ``H``."""
    trained = load_trained(model_dir)
    config, train, fit, held = trained.config, trained.train, trained.fit, trained.held
    fps = trained.dataset.fps
    risk, raw = trained.configured_risk()
    chosen = [risk.smooth(r, fps) for r in heldout.per_episode(held, raw)]
    # The reference, as heldout.evaluate scores it: smoothed alike, thresholded on the
    # calibration successes at the configured target.
    smoothing = replace(risk, name="q")
    fit_raw, held_raw = heldout.logistic_reference(train, fit, held, config.seed)
    fit_risk = [smoothing.smooth(r, fps) for r in heldout.per_episode(fit, fit_raw)]
    outcomes = heldout.per_episode(fit, fit.rewards)
    wins = [r for r, e in zip(fit_risk, outcomes, strict=True) if e[0] > 0]
    reference = [smoothing.smooth(r, fps) for r in heldout.per_episode(held, held_raw)]
    reference_threshold = threshold_for_false_alarms(wins, config.false_alarm_target, fps)
    risks = {"risk": (chosen, risk.threshold), "logistic": (reference, reference_threshold)}
    return risks, heldout.failure_frames(trained.dataset, held), fps, config.horizon


def intervals(model_dir: Path, seed: int = 0) -> dict[str, tuple[float, float, float]]:
    """:func:`bootstrap` of a model's held-out episodes."""
    risks, frames, fps, horizon = held_out_risks(model_dir)
    (chosen, threshold), (reference, _) = risks["risk"], risks["logistic"]
    return bootstrap(chosen, threshold, reference, frames, fps, horizon, seed)


def bootstrap(
    chosen: list[np.ndarray],
    threshold: float,
    reference: list[np.ndarray],
    frames: list[int | None],
    fps: float,
    horizon: int,
    seed: int = 0,
) -> dict[str, tuple[float, float, float]]:
    """Each figure of the risk ``chosen`` (alarm at ``threshold``) and the ``reference``
    as (value on these episodes, 2.5th and 97.5th percentile of the draws), and
    ``meets_all`` as (share of draws meeting every target, nan, nan)."""
    won, pairs = time_matched_pairs(chosen, frames, horizon, fps)
    ref_won, ref_pairs = time_matched_pairs(reference, frames, horizon, fps)
    failed = [(r, f) for r, f in zip(chosen, frames, strict=True) if f is not None]
    successes = [r for r, f in zip(chosen, frames, strict=True) if f is None]
    leads = np.array([lead_time(r, f, threshold, fps) for r, f in failed])
    alarms = np.array([longest_warning(r, threshold) > 0.5 * fps for r in successes], float)

    def figures(w_fail: np.ndarray, w_success: np.ndarray) -> np.ndarray:
        auroc = w_fail @ won @ w_success / (w_fail @ pairs @ w_success)
        ref = w_fail @ ref_won @ w_success / (w_fail @ ref_pairs @ w_success)
        lead = float(np.median(np.repeat(leads, w_fail.astype(int))))
        false_alarms = float(w_success @ alarms / w_success.sum())
        return np.array([auroc, ref, auroc - ref, lead, false_alarms])

    observed = figures(np.ones(len(failed)), np.ones(len(successes)))
    rng = np.random.default_rng(seed)
    draws = np.array(
        [
            figures(
                np.bincount(rng.integers(len(failed), size=len(failed)), minlength=len(failed)),
                np.bincount(
                    rng.integers(len(successes), size=len(successes)), minlength=len(successes)
                ),
            )
            for _ in range(DRAWS)
        ]
    )
    meets = (
        (draws[:, 0] >= TARGETS["auroc"])
        & (draws[:, 2] > 0)
        & (draws[:, 3] >= TARGETS["lead_s"])
        & (draws[:, 4] <= TARGETS["false_alarms"])
    )
    names = ("time_matched_auroc", "logistic_auroc", "difference", "lead_s", "false_alarms")
    low, high = np.percentile(draws, [2.5, 97.5], axis=0)
    out = {
        n: (float(v), float(lo), float(hi))
        for n, v, lo, hi in zip(names, observed, low, high, strict=True)
    }
    out["meets_all"] = (float(meets.mean()), float("nan"), float("nan"))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("models", nargs="+", type=Path, help="checkpoint folders")
    args = parser.parse_args()
    print(
        "| model | time-matched AUROC | logistic | difference | median lead (s) "
        "| false alarms | draws meeting all four |"
    )
    print("|---|---|---|---|---|---|---|")
    for model_dir in args.models:
        figures = intervals(model_dir)
        cells = [f"{v:.2f} [{lo:.2f}, {hi:.2f}]" for v, lo, hi in list(figures.values())[:-1]]
        print(f"| {model_dir.name} | {' | '.join(cells)} | {figures['meets_all'][0]:.2f} |")


if __name__ == "__main__":
    main()
