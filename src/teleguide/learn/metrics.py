"""How well a score warns of failure, on held-out episodes.

Frame level: positives are the frames of failed episodes from ``H`` frames before
their failure frame up to it; negatives are every frame of successful episodes. A
score here is a *risk* (higher = failure more likely): ``1 - Q~`` for the critic.
A warning is the risk above its threshold (``1 - tau`` for the critic).
"""

from __future__ import annotations

from dataclasses import dataclass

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


@dataclass(frozen=True)
class WarningQuality:
    """One score's figures on the held-out episodes."""

    auroc: float
    lead_time_median_s: float
    false_alarm_rate: float

    def to_dict(self) -> dict:
        """JSON-ready."""
        return {
            "auroc": self.auroc,
            "lead_time_median_s": self.lead_time_median_s,
            "false_alarm_rate": self.false_alarm_rate,
        }


def warning_quality(
    risks: list[np.ndarray],
    failure_frames: list[int | None],
    threshold: float,
    horizon: int,
    fps: float,
    false_alarm_s: float = 0.5,
) -> WarningQuality:
    """AUROC, median lead time over failed episodes, and the fraction of successful
    episodes warned for longer than ``false_alarm_s``."""
    pos, neg, leads, alarms = [], [], [], []
    for risk, f in zip(risks, failure_frames, strict=True):
        risk = np.asarray(risk, float)
        if f is None:
            neg.append(risk)
            alarms.append(longest_warning(risk, threshold) > false_alarm_s * fps)
        else:
            f = min(f, len(risk) - 1)
            pos.append(risk[max(f - horizon, 0) : f + 1])
            leads.append(lead_time(risk, f, threshold, fps))
    return WarningQuality(
        auroc=auroc(np.concatenate(pos) if pos else [], np.concatenate(neg) if neg else []),
        lead_time_median_s=float(np.median(leads)) if leads else float("nan"),
        false_alarm_rate=float(np.mean(alarms)) if alarms else float("nan"),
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
