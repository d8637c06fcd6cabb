"""Where the objects are before a failure: an xy distance from the recorded object
features 0, 0.5, 1 and 2 s before each failure frame of one cause, against the
successes' before their last frame, and the share of episodes beyond a tolerance.

A warning can only see a failure coming if the state shows it: a cup already off target
while it is carried down, a dish already shoved before it counts as knocked.

    python benchmarks/failure_geometry.py runs/pace/data/cup_handover --cause cup_off_target \\
        --distance cup target --tolerance 0.015
    python benchmarks/failure_geometry.py runs/data/soybean_scoop --cause bowl_knocked \\
        --drift bowl --tolerance 0.01

``--distance A B`` is between bodies or sites A and B; ``--drift A`` is how far A has moved
from where it was at the episode's first frame.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from teleguide.data.reader import load_dataset
from teleguide.data.schema import ENVIRONMENT

BEFORE_S = (0.0, 0.5, 1.0, 2.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("dataset", type=Path)
    parser.add_argument("--cause", required=True, help="the failure cause to look at")
    parser.add_argument("--distance", nargs=2, metavar=("A", "B"))
    parser.add_argument("--drift", metavar="A")
    parser.add_argument("--tolerance", type=float, required=True, help="m")
    parser.add_argument("--labels", type=Path, help="a labels file for the outcomes")
    args = parser.parse_args()
    if (args.distance is None) == (args.drift is None):
        parser.error("give one of --distance A B or --drift A")
    dataset = load_dataset(args.dataset, labels=args.labels)
    names = dataset.features[ENVIRONMENT]["names"]

    def columns(body: str) -> list[int]:
        wanted = [f"{body}.{a}" for a in "xy"]
        missing = [n for n in wanted if n not in names]
        if missing:
            parser.error(f"no object feature {missing}; the dataset has {names}")
        return [names.index(n) for n in wanted]

    first = columns(args.drift or args.distance[0])
    second = None if args.drift else columns(args.distance[1])
    groups: dict[str, list[list[float]]] = {args.cause: [], "success": []}
    for episode in dataset.episodes:
        index = int(episode["episode_index"])
        label = dataset.labels[index]
        group = "success" if label.success else str(episode.get("cause"))
        if group not in groups:
            continue
        env = dataset.episode(index)[ENVIRONMENT]
        other = env[:1, first] if second is None else env[:, second]
        distance = np.linalg.norm(env[:, first] - other, axis=1)
        frame = label.failure_at(len(distance))  # None for a success: its last frame
        last = len(distance) - 1 if frame is None else frame
        groups[group].append([distance[max(last - round(s * dataset.fps), 0)] for s in BEFORE_S])
    measure = f"drift of {args.drift}" if args.drift else "distance " + " to ".join(args.distance)
    print(f"{measure}, tolerance {args.tolerance * 100:.1f} cm")
    print(
        "| episodes | n | "
        + " | ".join(f"{s} s before: median cm, beyond" for s in BEFORE_S)
        + " |"
    )
    print("|---|---|" + "---|" * len(BEFORE_S))
    for group, rows in groups.items():
        if not rows:
            print(f"| {group} | 0 |" + " - |" * len(BEFORE_S))
            continue
        d = np.array(rows)
        cells = [
            f"{np.median(d[:, i]) * 100:.2f}, {np.mean(d[:, i] > args.tolerance):.2f}"
            for i in range(len(BEFORE_S))
        ]
        print(f"| {group} | {len(d)} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
