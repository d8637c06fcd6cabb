"""How sure the warning's held-out figures are: a bootstrap over episodes.

Each model's configured risk (its ``risk.json``, threshold included) and the logistic
reference (trained and smoothed as ``metrics.json``'s is; only its ranking is used) are
scored on the model's held-out episodes; the failed and the successful episodes are then
resampled with replacement, each group apart (2000 draws, seed 0), and every figure
recomputed: the time-matched AUROC of both and their difference, the risk's median lead
and false-alarm rate. Thresholds stay as fitted (from the calibration episodes, not
these). The next column is the share of draws that meet all four targets of the warning issue
(time-matched AUROC >= 0.85 and above the reference's, median lead >= 0.5 s, false
alarms <= 0.10): how often a held-out split of this size would show them. A draw in
which a figure is undefined (no time-matched pair: every resampled failure too late for
the successes) counts as not meeting them; the last column says how many there were.

    python benchmarks/warning_intervals.py runs/warn/models/peg_insert runs/warn/models/cup_handover
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from teleguide.learn import heldout
from teleguide.learn.metrics import lead_time, longest_warning, time_matched_pairs
from teleguide.learn.risk import Risk
from teleguide.learn.score import load_trained

DRAWS = 2000
TARGETS = {"auroc": 0.85, "lead_s": 0.5, "false_alarms": 0.10}


def held_out_risks(
    model_dir: Path,
) -> tuple[list[np.ndarray], float, list[np.ndarray], list[int | None], float, int]:
    """On the model's held-out episodes: its configured risk, smoothed, and the risk's
    threshold; the logistic reference, smoothed alike; the failure frames, fps and ``H``."""
    trained = load_trained(model_dir)
    config, held = trained.config, trained.held
    fps = trained.dataset.fps
    risk, raw = trained.configured_risk()
    chosen = [risk.smooth(r, fps) for r in heldout.per_episode(held, raw)]
    smoothing = Risk(name="q", smoothing_s=config.risk_smoothing_s)  # as heldout.evaluate
    _, held_raw = heldout.logistic_reference(trained.train, trained.fit, held, config.seed)
    reference = [smoothing.smooth(r, fps) for r in heldout.per_episode(held, held_raw)]
    frames = heldout.failure_frames(trained.dataset, held)
    return chosen, risk.threshold, reference, frames, fps, config.horizon


def intervals(model_dir: Path, seed: int = 0) -> dict[str, tuple[float, float, float]]:
    """:func:`bootstrap` of a model's held-out episodes."""
    return bootstrap(*held_out_risks(model_dir), seed=seed)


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
    ``meets_all`` as (share of draws meeting every target, undefined draws, nan)."""
    if None not in frames or all(f is None for f in frames):
        raise ValueError("a bootstrap of the warning needs failed and successful episodes")
    won, pairs = time_matched_pairs(chosen, frames, horizon, fps)
    ref_won, ref_pairs = time_matched_pairs(reference, frames, horizon, fps)
    failed = [(r, f) for r, f in zip(chosen, frames, strict=True) if f is not None]
    successes = [r for r, f in zip(chosen, frames, strict=True) if f is None]
    leads = np.array([lead_time(r, f, threshold, fps) for r, f in failed])
    alarms = np.array([longest_warning(r, threshold) > 0.5 * fps for r in successes], float)

    def ratio(numerator: float, denominator: float) -> float:
        return numerator / denominator if denominator > 0 else float("nan")

    def figures(w_fail: np.ndarray, w_success: np.ndarray) -> np.ndarray:
        auroc = ratio(w_fail @ won @ w_success, w_fail @ pairs @ w_success)
        ref = ratio(w_fail @ ref_won @ w_success, w_fail @ ref_pairs @ w_success)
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
    undefined = np.isnan(draws).any(axis=1)
    meets = (
        ~undefined
        & (draws[:, 0] >= TARGETS["auroc"])
        & (draws[:, 2] > 0)
        & (draws[:, 3] >= TARGETS["lead_s"])
        & (draws[:, 4] <= TARGETS["false_alarms"])
    )
    names = ("time_matched_auroc", "logistic_auroc", "difference", "lead_s", "false_alarms")
    low, high = np.nanpercentile(draws, [2.5, 97.5], axis=0)
    out = {
        n: (float(v), float(lo), float(hi))
        for n, v, lo, hi in zip(names, observed, low, high, strict=True)
    }
    out["meets_all"] = (float(meets.mean()), float(undefined.sum()), float("nan"))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("models", nargs="+", type=Path, help="checkpoint folders")
    args = parser.parse_args()
    print(
        "| model | time-matched AUROC | logistic | difference | median lead (s) "
        "| false alarms | draws meeting all four | undefined draws |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for model_dir in args.models:
        figures = intervals(model_dir)
        cells = [f"{v:.2f} [{lo:.2f}, {hi:.2f}]" for v, lo, hi in list(figures.values())[:-1]]
        share, undefined, _ = figures["meets_all"]
        print(f"| {model_dir.name} | {' | '.join(cells)} | {share:.2f} | {undefined:.0f} |")


if __name__ == "__main__":
    main()
