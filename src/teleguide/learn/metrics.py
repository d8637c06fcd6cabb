"""How well a score warns of failure, on held-out episodes.

Frame level: positives are the frames of failed episodes from ``H`` frames before
their failure frame up to it; negatives are every frame of successful episodes. A
score here is a *risk* (higher = failure more likely): ``1 - Q~`` for the critic.
A warning is the risk above its threshold (``1 - tau`` for the critic).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike


def auroc(positives: ArrayLike, negatives: ArrayLike) -> float:
    """Area under the ROC curve (Mann-Whitney, ties counted half)."""
    pos, neg = np.asarray(positives, float), np.asarray(negatives, float)
    if not pos.size or not neg.size:
        return float("nan")
    ranks = _ranks(np.concatenate([pos, neg]))
    return float((ranks[: pos.size].sum() - pos.size * (pos.size + 1) / 2) / (pos.size * neg.size))


def _ranks(x: np.ndarray) -> np.ndarray:
    """1-based ranks, ties given their average rank."""
    order = np.argsort(x, kind="mergesort")
    _, first, counts = np.unique(x[order], return_index=True, return_counts=True)
    ranks = np.empty(len(x))
    ranks[order] = np.repeat(first + 0.5 * (counts - 1) + 1.0, counts)
    return ranks


def lead_time(risk: np.ndarray, failure_frame: int, threshold: float, fps: float) -> float:
    """Seconds before the failure frame from which the risk stays above the threshold
    up to the failure (0 when it is not above it at the failure frame)."""
    f = min(int(failure_frame), len(risk) - 1)
    above = np.asarray(risk[: f + 1]) > threshold
    if not above[-1]:
        return 0.0
    quiet = np.flatnonzero(~above)
    start = quiet[-1] + 1 if quiet.size else 0
    return (f - start) / fps


def longest_warning(risk: np.ndarray, threshold: float) -> int:
    """Frames of the longest unbroken stretch with the risk above the threshold."""
    best = run = 0
    for above in np.asarray(risk) > threshold:
        run = run + 1 if above else 0
        best = max(best, run)
    return best


def _by_outcome(
    risks: list[np.ndarray], failure_frames: list[int | None]
) -> tuple[list[tuple[np.ndarray, int]], list[np.ndarray]]:
    """Failed episodes as (risk, failure frame within it) and successful ones' risks."""
    failed, successes = [], []
    for risk, f in zip(risks, failure_frames, strict=True):
        risk = np.asarray(risk, float)
        if f is None:
            successes.append(risk)
        else:
            failed.append((risk, min(int(f), len(risk) - 1)))
    return failed, successes


def frame_auroc(risks: list[np.ndarray], failure_frames: list[int | None], horizon: int) -> float:
    """Frame-level AUROC: the ``H`` frames up to each failure against every frame of the
    successful episodes."""
    failed, successes = _by_outcome(risks, failure_frames)
    pos = [r[max(f - horizon, 0) : f + 1] for r, f in failed]
    empty = np.zeros(0)
    return auroc(
        np.concatenate(pos) if pos else empty, np.concatenate(successes) if successes else empty
    )


def _rank_counts(value: float, others: np.ndarray) -> tuple[float, float]:
    """Pairs won and tied by ``value`` against ``others``."""
    return float(np.count_nonzero(others < value)), float(np.count_nonzero(others == value))


def time_matched_pairs(
    risks: list[np.ndarray],
    failure_frames: list[int | None],
    horizon: int,
    fps: float,
    window_s: float = 0.5,
) -> tuple[np.ndarray, np.ndarray]:
    """The time-matched comparisons, per (failed episode, successful episode): pairs won
    (ties counted half) and pairs compared, over the failed episode's positive frames and
    the successful one's frames at the same time since start, ``+-window_s`` around it
    (clipped at the start, symmetric, and only where the success lasts past it). Summed,
    they give :func:`time_matched_auroc`; weighted, a bootstrap of it."""
    w = max(round(window_s * fps), 0)
    failed, successes = _by_outcome(risks, failure_frames)
    won = np.zeros((len(failed), len(successes)))
    pairs = np.zeros_like(won)
    for i, (risk, f) in enumerate(failed):
        for j in range(max(f - horizon, 0), f + 1):
            d = min(w, j)
            for k, success in enumerate(successes):
                if len(success) > j + d:
                    others = success[j - d : j + d + 1]
                    wins, ties = _rank_counts(risk[j], others)
                    won[i, k] += wins + 0.5 * ties
                    pairs[i, k] += others.size
    return won, pairs


def time_matched_auroc(
    risks: list[np.ndarray],
    failure_frames: list[int | None],
    horizon: int,
    fps: float,
    window_s: float = 0.5,
) -> float:
    """AUROC of positive frames against successful episodes' frames at the same time since
    start (:func:`time_matched_pairs`), so that time alone gives exactly 0.5."""
    won, pairs = time_matched_pairs(risks, failure_frames, horizon, fps, window_s)
    return float(won.sum() / pairs.sum()) if pairs.sum() else float("nan")


def early_pairs(
    risks: list[np.ndarray], failure_frames: list[int | None], lead_s: float, fps: float
) -> tuple[np.ndarray, np.ndarray]:
    """The early-warning comparisons, per (failed episode, successful episode): pairs won
    (ties counted half) and pairs compared, of the failed episode's risk ``lead_s`` before
    its failure frame against the successful one's at the same frame (a failure earlier
    than the lead, or a success shorter than that frame, compares nothing)."""
    lead = round(lead_s * fps)
    failed, successes = _by_outcome(risks, failure_frames)
    won = np.zeros((len(failed), len(successes)))
    pairs = np.zeros_like(won)
    for i, (risk, f) in enumerate(failed):
        k = f - lead
        if k < 0:
            continue
        value = float(risk[k])
        for j, success in enumerate(successes):
            if len(success) > k:
                other = float(success[k])
                won[i, j] = 1.0 if other < value else 0.5 if other == value else 0.0
                pairs[i, j] = 1.0
    return won, pairs


def early_auroc(
    risks: list[np.ndarray], failure_frames: list[int | None], lead_s: float, fps: float
) -> float:
    """AUROC of each failed episode's risk ``lead_s`` before its failure frame against
    every successful episode's risk at the same frame (:func:`early_pairs`)."""
    won, pairs = early_pairs(risks, failure_frames, lead_s, fps)
    return float(won.sum() / pairs.sum()) if pairs.sum() else float("nan")


def sustained_peak(risk: np.ndarray, frames: int) -> float:
    """The highest threshold the risk stays above for more than ``frames`` frames in a
    row (the largest minimum over windows of ``frames + 1``); -inf if shorter."""
    risk = np.asarray(risk, float)
    k = int(frames) + 1
    if len(risk) < k:
        return float("-inf")
    windows = np.lib.stride_tricks.sliding_window_view(risk, k)
    return float(windows.min(axis=1).max())


def threshold_for_false_alarms(
    success_risks: list[np.ndarray], target: float, fps: float, false_alarm_s: float = 0.5
) -> float:
    """The threshold at which a *new* successful episode, drawn like these, is warned for
    longer than ``false_alarm_s`` with probability at most ``target`` (a warning is the
    risk *above* it).

    Split conformal: with ``n`` calibration episodes, a new one's sustained peak exceeds
    the ``(n - k)``-th smallest of theirs with probability ``(k + 1) / (n + 1)``, so ``k``
    is the largest count with ``(k + 1) / (n + 1) <= target``. Letting ``target`` of *these*
    episodes stay above instead would miss the target on new ones by about ``1 / n``.
    """
    if not success_risks:
        return 0.5
    frames = int(false_alarm_s * fps)
    peaks = np.sort([sustained_peak(r, frames) for r in success_risks])
    allowed = int(np.floor(target * (len(peaks) + 1) + 1e-9)) - 1  # may stay above
    if allowed < 0:  # too few episodes for the target: none may stay above
        return float(peaks[-1])
    return float(peaks[len(peaks) - 1 - allowed]) if allowed < len(peaks) else float("-inf")


@dataclass(frozen=True)
class WarningQuality:
    """One risk's figures on the held-out episodes."""

    auroc: float  # frame level
    time_matched_auroc: float
    early_auroc_0_5s: float
    early_auroc_1s: float
    lead_time_median_s: float
    false_alarm_rate: float
    threshold: float

    def to_dict(self) -> dict:
        """JSON-ready."""
        return asdict(self)


def warning_quality(
    risks: list[np.ndarray],
    failure_frames: list[int | None],
    threshold: float,
    horizon: int,
    fps: float,
    false_alarm_s: float = 0.5,
) -> WarningQuality:
    """Every figure of one risk: frame-level, time-matched and early-warning AUROC, the
    median lead time over failed episodes, and the share of successful episodes warned
    for longer than ``false_alarm_s``."""
    failed, successes = _by_outcome(risks, failure_frames)
    alarms = [longest_warning(r, threshold) > false_alarm_s * fps for r in successes]
    leads = [lead_time(r, f, threshold, fps) for r, f in failed]
    return WarningQuality(
        auroc=frame_auroc(risks, failure_frames, horizon),
        time_matched_auroc=time_matched_auroc(risks, failure_frames, horizon, fps),
        early_auroc_0_5s=early_auroc(risks, failure_frames, 0.5, fps),
        early_auroc_1s=early_auroc(risks, failure_frames, 1.0, fps),
        lead_time_median_s=float(np.median(leads)) if leads else float("nan"),
        false_alarm_rate=float(np.mean(alarms)) if alarms else float("nan"),
        threshold=float(threshold),
    )


def plot_scores(
    scores: list[np.ndarray], failure_frames: list[int | None], tau: float, fps: float, out
) -> None:
    """``Q~`` over time for a few successful and failed episodes, with ``tau``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), sharey=True)
    shown = {True: 0, False: 0}
    for q, f in zip(scores, failure_frames, strict=True):
        ok = f is None
        if shown[ok] >= 4:
            continue
        ax = axes[0 if ok else 1]
        t = np.arange(len(q)) / fps
        line = ax.plot(t, q, lw=1.2)[0]
        if f is not None:  # a failed episode (not ``ok``): mark its failure frame
            ax.axvline(f / fps, color=line.get_color(), ls=":", lw=1)
        shown[ok] += 1
    for ax, title in zip(axes, ("successful", "failed (dotted: failure frame)"), strict=True):
        ax.axhline(tau, color="k", ls="--", lw=1, label="tau")
        ax.set_title(f"held-out {title} episodes")
        ax.set_xlabel("time (s)")
    axes[0].set_ylabel("normalised success score Q~")
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
