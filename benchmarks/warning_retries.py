"""False alarms of a trained warning, split by whether the successful episode was retried.

A simulated operator who sees a miss (a peg on the rim, a cup set down beside its target,
a cap pull that slipped) backs off and tries again; such an episode can still succeed. A
warning during that near-miss counts as a false alarm in ``metrics.json``, though the
episode was one step from failing. This script re-scores each model's held-out episodes
with its own ``risk.json`` (threshold included) and reports the false-alarm rate among
successes on the first attempt and among retried successes.

    python benchmarks/warning_retries.py runs/warn/models/peg_insert runs/warn/models/cup_handover
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from teleguide.learn import heldout
from teleguide.learn.metrics import longest_warning
from teleguide.learn.score import load_trained


def breakdown(model_dir: Path, false_alarm_s: float = 0.5) -> dict[str, tuple[int, int]]:
    """``{"first attempt": (warned, successes), "retried": (warned, successes)}`` on the
    model's scored episodes."""
    trained = load_trained(model_dir)
    risk, raw = trained.configured_risk()
    dataset, held = trained.dataset, trained.held
    attempts = {int(e["episode_index"]): int(e.get("attempts", 1)) for e in dataset.episodes}
    frames = int(false_alarm_s * dataset.fps)
    counts = {"first attempt": [0, 0], "retried": [0, 0]}
    episodes = np.unique(held.episode_index)
    risks = heldout.per_episode(held, raw)
    for episode, values, failure in zip(
        episodes, risks, heldout.failure_frames(dataset, held), strict=True
    ):
        if failure is not None:
            continue
        group = counts["retried" if attempts[int(episode)] > 1 else "first attempt"]
        group[0] += longest_warning(risk.smooth(values, dataset.fps), risk.threshold) > frames
        group[1] += 1
    return {k: (v[0], v[1]) for k, v in counts.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("models", nargs="+", type=Path, help="checkpoint folders")
    args = parser.parse_args()
    print("| model | first-attempt successes warned | retried successes warned |")
    print("|---|---|---|")
    for model_dir in args.models:
        parts = breakdown(model_dir)
        cells = [f"{w} of {n} ({w / n:.2f})" if n else "none" for w, n in parts.values()]
        print(f"| {model_dir.name} | {cells[0]} | {cells[1]} |")


if __name__ == "__main__":
    main()
