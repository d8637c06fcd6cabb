"""The warning's lead, failure cause by failure cause.

A median lead over every failed episode hides which failures a warning can see coming:
an e-stop whose force rises within a frame, a cup that slides as it is set down, a
time-out. This script re-scores each model's scored episodes (held-out, or validation
for a ``--split validation`` model) with its own ``risk.json`` (threshold included) and
prints, per cause, how many failures there were, how many were warned at least 0.5 s
ahead, and the median lead; and how many successes were warned for longer than 0.5 s.

    python benchmarks/warning_causes.py runs/warn/models/peg_insert runs/warn/models/box_open
"""

from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path

import numpy as np

from teleguide.learn import heldout
from teleguide.learn.metrics import lead_time, longest_warning
from teleguide.learn.score import load_trained

LEAD_S = 0.5  # a warning this far ahead counts as warned in time
FALSE_ALARM_S = 0.5  # a success warned for longer than this was falsely alarmed


def by_cause(model_dir: Path) -> tuple[dict[str, list[float]], list[bool]]:
    """Each failure cause's leads (s) and each success's alarm, on the scored episodes."""
    trained = load_trained(model_dir)
    risk, raw = trained.configured_risk()
    dataset, held = trained.dataset, trained.held
    causes = {int(e["episode_index"]): str(e.get("cause") or "unknown") for e in dataset.episodes}
    leads: dict[str, list[float]] = defaultdict(list)
    alarms: list[bool] = []
    episodes = np.unique(held.episode_index)
    frames = heldout.failure_frames(dataset, held)
    for episode, values, failure in zip(
        episodes, heldout.per_episode(held, raw), frames, strict=True
    ):
        smoothed = risk.smooth(values, dataset.fps)
        if failure is None:
            alarms.append(longest_warning(smoothed, risk.threshold) > FALSE_ALARM_S * dataset.fps)
        else:
            lead = lead_time(smoothed, failure, risk.threshold, dataset.fps)
            leads[causes[int(episode)]].append(lead)
    return dict(leads), alarms


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("models", nargs="+", type=Path, help="checkpoint folders")
    args = parser.parse_args()
    print(f"| model | cause | episodes | warned (>= {LEAD_S} s ahead) | median lead (s) |")
    print("|---|---|---|---|---|")
    for model_dir in args.models:
        leads, alarms = by_cause(model_dir)
        for cause, values in sorted(leads.items()):
            ahead = sum(v >= LEAD_S for v in values)
            median = float(np.median(values))
            print(f"| {model_dir.name} | {cause} | {len(values)} | {ahead} | {median:.2f} |")
        warned = sum(alarms)
        label = f"(successes; warned > {FALSE_ALARM_S} s)"
        print(f"| {model_dir.name} | {label} | {len(alarms)} | {warned} | - |")


if __name__ == "__main__":
    main()
