"""Cross-validated warning figures (``LearnConfig.folds``): every episode held out once.

One held-out split of 64 episodes is too noisy to judge the warning by (peg's time-matched
AUROC 0.95 [0.91, 0.99], cup's 0.68 [0.43, 0.92]). With ``K`` folds, ``K`` critics are
trained, each on the episodes of the other folds, and each scores the episodes of its own
fold; each fold's risk and threshold are fitted on its training folds alone (their
calibration episodes), as a single split's are. The held-out predictions of all folds,
pooled, give the figures over every episode, and a bootstrap over episodes gives their
intervals; the time and logistic references go through the same folds.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass

import numpy as np

from teleguide.data.reader import Dataset
from teleguide.errors import CheckpointError, ConfigError
from teleguide.learn.metrics import (
    early_pairs,
    lead_time,
    longest_warning,
    time_matched_auroc,
    time_matched_pairs,
)

FOLDS_DIR = "folds"  # OUT/folds/<k>: the critic of fold k, trained without its episodes
DRAWS = 2000  # bootstrap resamples of the episodes (each outcome apart)
FALSE_ALARM_S = 0.5  # a success warned for longer than this is a false alarm
# The scores that go through the folds: the configured risk and both references.
SCORES = ("chosen", "time_alone", "logistic")


def assign_folds(dataset: Dataset, folds: int, seed: int) -> list[list[int]]:
    """The held-out episodes of each of ``folds`` folds: stratified by outcome and by
    operator skill (each stratum shuffled by ``seed`` and dealt round the folds), so that
    every fold holds each kind of episode in its share. Refused, with the counts, when a
    fold would hold no failure or no success."""
    strata: dict[tuple[bool, str], list[int]] = defaultdict(list)
    skills = {int(e["episode_index"]): str(e.get("skill", "")) for e in dataset.episodes}
    for index, label in sorted(dataset.labels.items()):
        strata[(label.success, skills.get(index, ""))].append(index)
    rng = np.random.default_rng(seed)
    out: list[list[int]] = [[] for _ in range(folds)]
    dealt = 0  # where the next stratum starts dealing, so small strata spread out
    for key in sorted(strata):
        group = strata[key]
        rng.shuffle(group)
        for i, episode in enumerate(group):
            out[(dealt + i) % folds].append(episode)
        dealt += len(group)
    for k, held in enumerate(out):
        failures = sum(not dataset.labels[i].success for i in held)
        if failures == 0 or failures == len(held):
            total = sum(not lab.success for lab in dataset.labels.values())
            raise ConfigError(
                f"LearnConfig.folds {folds}: fold {k} of {dataset.root} would hold "
                f"{len(held)} episodes, {failures} of them failed (the dataset has "
                f"{len(dataset.labels)} episodes, {total} failed); ask for fewer folds"
            )
    return [sorted(held) for held in out]


@dataclass(frozen=True)
class HeldOutRisks:
    """Smoothed risks on held-out episodes, as the warning figures read them: for each
    of :data:`SCORES`, each episode's risk over its frames and the alarm threshold that
    applies to it (its fold's)."""

    episodes: list[int]
    failure_frames: list[int | None]
    risks: dict[str, list[np.ndarray]]
    thresholds: dict[str, np.ndarray]

    def time_matched_auroc(self, horizon: int, fps: float) -> float:
        """The configured risk's time-matched AUROC on these episodes."""
        return time_matched_auroc(self.risks["chosen"], self.failure_frames, horizon, fps)

    @staticmethod
    def pooled(parts: list[HeldOutRisks]) -> HeldOutRisks:
        """The held-out episodes of every fold together; refused where a fold holds an
        episode another does."""
        episodes = [e for p in parts for e in p.episodes]
        if len(set(episodes)) != len(episodes):
            twice = sorted({e for e in episodes if episodes.count(e) > 1})
            raise CheckpointError(f"folds that hold the same episodes out: {twice[:10]}")
        return HeldOutRisks(
            episodes=[e for p in parts for e in p.episodes],
            failure_frames=[f for p in parts for f in p.failure_frames],
            risks={n: [r for p in parts for r in p.risks[n]] for n in SCORES},
            thresholds={n: np.concatenate([p.thresholds[n] for p in parts]) for n in SCORES},
        )


# The figures of the bootstrap, in the order of its draws' columns.
FIGURES = (
    "time_matched_auroc",
    "early_auroc_0_5s",
    "early_auroc_1s",
    "lead_time_median_s",
    "false_alarm_rate",
    "time_alone_auroc",
    "logistic_auroc",
    "difference_to_logistic",
)


def bootstrap(
    held: HeldOutRisks, horizon: int, fps: float, draws: int = DRAWS, seed: int = 0
) -> tuple[dict[str, float], np.ndarray]:
    """Each figure of :data:`FIGURES` on ``held``, and ``draws`` resamples of them
    ``(draws, len(FIGURES))``: the failed and the successful episodes drawn with
    replacement, each group apart (its size kept). AUROCs are time-matched, or ``lead_s``
    ahead for the early ones; ``difference_to_logistic`` is the configured risk's
    time-matched AUROC less the logistic reference's, paired on the same draws. A figure a
    draw leaves undefined (no pair to compare) is NaN there."""
    frames = held.failure_frames
    if None not in frames or all(f is None for f in frames):
        raise ValueError("a bootstrap of the warning needs failed and successful episodes")
    failed = [i for i, f in enumerate(frames) if f is not None]
    successes = [i for i, f in enumerate(frames) if f is None]
    chosen, limits = held.risks["chosen"], held.thresholds["chosen"]
    pairs = {
        "time_matched_auroc": time_matched_pairs(chosen, frames, horizon, fps),
        "early_auroc_0_5s": early_pairs(chosen, frames, 0.5, fps),
        "early_auroc_1s": early_pairs(chosen, frames, 1.0, fps),
        "time_alone_auroc": time_matched_pairs(held.risks["time_alone"], frames, horizon, fps),
        "logistic_auroc": time_matched_pairs(held.risks["logistic"], frames, horizon, fps),
    }
    leads = np.array([lead_time(chosen[i], frames[i], limits[i], fps) for i in failed])  # type: ignore[arg-type]
    alarms = np.array(
        [longest_warning(chosen[i], limits[i]) > FALSE_ALARM_S * fps for i in successes], float
    )

    def figures(w_fail: np.ndarray, w_success: np.ndarray) -> np.ndarray:
        def ratio(name: str) -> float:
            won, compared = pairs[name]
            n = w_fail @ compared @ w_success
            return float(w_fail @ won @ w_success / n) if n > 0 else float("nan")

        aurocs = {name: ratio(name) for name in pairs}
        lead = float(np.median(np.repeat(leads, w_fail.astype(int))))
        false_alarms = float(w_success @ alarms / w_success.sum())
        return np.array(
            [
                aurocs["time_matched_auroc"],
                aurocs["early_auroc_0_5s"],
                aurocs["early_auroc_1s"],
                lead,
                false_alarms,
                aurocs["time_alone_auroc"],
                aurocs["logistic_auroc"],
                aurocs["time_matched_auroc"] - aurocs["logistic_auroc"],
            ]
        )

    observed = figures(np.ones(len(failed)), np.ones(len(successes)))
    rng = np.random.default_rng(seed)

    def resample(n: int) -> np.ndarray:
        return np.bincount(rng.integers(n, size=n), minlength=n).astype(float)

    samples = np.array(
        [figures(resample(len(failed)), resample(len(successes))) for _ in range(draws)]
    )
    return dict(zip(FIGURES, observed.tolist(), strict=True)), samples


def cross_validated(
    held: HeldOutRisks, horizon: int, fps: float, draws: int = DRAWS, seed: int = 0
) -> dict:
    """``metrics.json``'s ``cross_validated`` block: each figure over the pooled held-out
    episodes with its 95% bootstrap interval (``<figure>_interval``)."""
    observed, samples = bootstrap(held, horizon, fps, draws, seed)
    low, high = np.nanpercentile(samples, [2.5, 97.5], axis=0)
    block: dict = {
        "episodes": len(held.episodes),
        "failures": sum(f is not None for f in held.failure_frames),
        "bootstrap_draws": draws,
    }
    for k, name in enumerate(FIGURES):
        block[name] = observed[name]
        block[f"{name}_interval"] = [float(low[k]), float(high[k])]
    return block
