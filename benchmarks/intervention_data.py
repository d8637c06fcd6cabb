"""What an intervention collection holds: per task, episodes and outcomes by skill, the
takeovers, and the share of frames the watching expert acted in, overall and near the goal.

    python benchmarks/intervention_data.py runs/intervene/data/peg_insert \
        runs/intervene/data/cup_handover
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from teleguide.data.reader import load_dataset
from teleguide.data.schema import ENVIRONMENT, INTERVENTION


def describe(root: Path) -> str:
    """One Markdown row per skill and one for all, of the dataset at ``root``."""
    dataset = load_dataset(root)
    if INTERVENTION not in dataset.features:
        raise SystemExit(f"{root}: no {INTERVENTION} feature (collect with --intervene expert)")
    names = dataset.features[ENVIRONMENT]["names"]
    relation = [i for i, n in enumerate(names) if "@" in n and n.rsplit(".", 1)[1] in "xyz"][:3]
    rows: dict[str, list[tuple[bool, int, int, int, int, int]]] = {}
    for episode in dataset.episodes:
        index = int(episode["episode_index"])
        frames = dataset.episode(index)
        taken = np.asarray(frames[INTERVENTION], dtype=bool).reshape(-1)
        offset = np.asarray(frames[ENVIRONMENT])[:, relation]
        near = np.linalg.norm(offset, axis=1) < 0.15  # the goal value's radius
        row = (
            episode["outcome"] == "success",
            int(episode.get("takeovers", 0)),
            len(taken),
            int(taken.sum()),
            int(near.sum()),
            int((taken & near).sum()),
        )
        rows.setdefault(str(episode["skill"]), []).append(row)
    out = []
    every = [r for skill in rows.values() for r in skill]
    for skill, group in [*sorted(rows.items()), ("all", every)]:
        a = np.array(group, dtype=float)
        out.append(
            f"| {root.name} | {skill} | {len(a)} | "
            f"{int(a[:, 0].sum())} | {a[:, 1].mean():.1f} | {(a[:, 1] > 0).mean():.0%} | "
            f"{a[:, 3].sum() / a[:, 2].sum():.0%} | {a[:, 5].sum() / max(a[:, 4].sum(), 1):.0%} |"
        )
    return "\n".join(out)


def main(roots: list[str]) -> None:
    print("| task | skill | episodes | successes | takeovers per episode | episodes with any "
          "| frames the expert's | near the goal, the expert's |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for root in roots:
        print(describe(Path(root)))


if __name__ == "__main__":
    main(sys.argv[1:])
