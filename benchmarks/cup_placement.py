"""Where the cup is when a hand-over fails: its distance from the target before the
failure frame, against the successes' before their last frame.

``cup_off_target`` is judged once the cup rests, let go of, more than the task's
placement tolerance from the target. If the cup were already off target while it was
carried down, a warning could see it coming; this prints how far off it is 0, 0.5 and 1 s
before the failure frame (the successes: before their last frame), and the share beyond
the tolerance.

    python benchmarks/cup_placement.py runs/pace/data/cup_handover
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from teleguide.data.reader import load_dataset
from teleguide.data.schema import ENVIRONMENT
from teleguide.sim.tasks.cup_handover import PLACE_TOL

BEFORE_S = (0.0, 0.5, 1.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("dataset", type=Path, help="a cup_handover dataset")
    args = parser.parse_args()
    dataset = load_dataset(args.dataset)
    names = dataset.features[ENVIRONMENT]["names"]
    cup = [names.index(f"cup.{a}") for a in "xy"]
    target = [names.index(f"target.{a}") for a in "xy"]
    groups: dict[str, list[np.ndarray]] = {"cup_off_target": [], "success": []}
    for episode in dataset.episodes:
        group = "success" if episode["outcome"] == "success" else str(episode["cause"])
        if group not in groups:
            continue
        env = dataset.episode(int(episode["episode_index"]))[ENVIRONMENT]
        distance = np.linalg.norm(env[:, cup] - env[:, target], axis=1)
        last = len(distance) - 1 if group == "success" else int(episode["failure_frame"])
        at = [distance[max(last - round(s * dataset.fps), 0)] for s in BEFORE_S]
        groups[group].append(np.array(at))
    print(f"placement tolerance {PLACE_TOL * 100:.1f} cm")
    print("| episodes | n | " + " | ".join(f"{s} s before: median cm, beyond" for s in BEFORE_S))
    print("|---|---|" + "---|" * len(BEFORE_S))
    for group, rows in groups.items():
        d = np.array(rows)
        cells = [
            f"{np.median(d[:, i]) * 100:.2f}, {np.mean(d[:, i] > PLACE_TOL):.2f}"
            for i in range(len(BEFORE_S))
        ]
        print(f"| {group} | {len(d)} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
