"""What an intervention collection holds: per task, episodes and outcomes by skill, the
takeovers, and the share of frames the watching expert acted in, overall and near the goal.
With ``--model DIR`` (a checkpoint trained on one of them), also how the commands move the
part across its goal, by its offset: one frame's command and the takeover model's fit, the
cosine of the part's motion across with the way back to the goal's axis, its speed across
and its vertical speed, on the frames within 3 cm of the goal's height.

    python benchmarks/intervention_data.py runs/intervene/data/peg_insert \
        runs/intervene/data/cup_handover
    python benchmarks/intervention_data.py --model runs/intervene/models/peg_insert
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


BINS = ((0.0, 0.003), (0.003, 0.006), (0.006, 0.012), (0.012, 0.05))  # m, offset across


def steering(model_dir: Path) -> str:
    """The table of how the commands move the part across, by offset (see the module)."""
    from teleguide.learn.config import LearnConfig
    from teleguide.learn.intervention import intervened, takeover_examples
    from teleguide.sim.lookahead import _training_geometry

    model, geometry, dataset, t = _training_geometry(model_dir, LearnConfig(), "the table")
    if model.takeover is None:
        raise SystemExit(f"{model_dir}: no takeover model (train on an --intervene dataset)")
    x, v, taken = takeover_examples(geometry, t, intervened(dataset, t))
    fitted = model.takeover.velocity(x)
    offset, radius = x[:, :2], np.hypot(x[:, 0], x[:, 1])
    near = np.abs(x[:, 2]) < 0.03
    lines = [
        "| commands | offset (mm) | frames | cosine across with the way back | speed across "
        "(mm/s) | vertical (mm/s) |",
        "|---|---|---|---|---|---|",
    ]
    for label, velocity, chosen in (
        ("the expert's, one frame", v, taken),
        ("the operators', one frame", v, ~taken),
        ("the takeover model's fit", fitted, np.ones(len(x), dtype=bool)),
    ):
        for low, high in BINS:
            rows = chosen & near & (radius >= low) & (radius < high)
            if rows.sum() < 5:
                continue
            across = velocity[rows, :2]
            speed = np.hypot(across[:, 0], across[:, 1])
            cosine = -(offset[rows] * across).sum(1) / (radius[rows] * speed + 1e-12)
            lines.append(
                f"| {label} | {low * 1e3:.0f}-{high * 1e3:.0f} | {int(rows.sum())} | "
                f"{cosine.mean():+.2f} | {speed.mean() * 1e3:.1f} | "
                f"{velocity[rows, 2].mean() * 1e3:+.1f} |"
            )
    return "\n".join(lines)


def main(roots: list[str], model: Path | None = None) -> None:
    if model is not None:
        print(steering(model))
        return
    print("| task | skill | episodes | successes | takeovers per episode | episodes with any "
          "| frames the expert's | near the goal, the expert's |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for root in roots:
        print(describe(Path(root)))


if __name__ == "__main__":
    args = sys.argv[1:]
    if args[:1] == ["--model"] and len(args) == 2:
        main([], Path(args[1]))
    else:
        main(args)
