"""What in the data says where to hold a part back? (the hold-back tables)

On a trained model's own episodes, for ``peg_insert`` or ``cup_handover``:

1. *What the episodes show*: the training frames within 8 mm above the goal, by the part's
   offset across it (read from the goal-frame positions, as every learner reads them): the
   share that go 10 mm in within 1 s, that fail within 1 s, and whose episode succeeds.
2. *Where the goal value peaks*: the offset across the goal at which the goal value (the
   episode's success from the goal-frame positions) is highest, at four heights.
3. *The near-term value's case for holding back*: its gain from a move across of
   ``GuidanceConfig.hold_back_radius`` (the most over eight directions), by height and
   offset (along the diagonal of the goal's frame), in hundredths.
4. *Holding back on the held-out frames*: where the oracle holds back and where it does
   not, the share of frames on which the near-term hold-back moves the part up and its mean
   speed, and its share on frames near the goal (under 15 mm) with the part on its axis
   (under 2 mm off), for the defaults and ``--settings`` (threshold, saturation, radius).

    python benchmarks/hold_back_signals.py --task peg_insert --model runs/models/peg_insert
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import tyro

from teleguide.assist.guidance import GuidanceConfig
from teleguide.data.reader import load_dataset
from teleguide.data.transitions import build_transitions
from teleguide.diagnostics.agreement import approach_frames, observations
from teleguide.diagnostics.approach import Layout
from teleguide.learn.export import NumpyModel
from teleguide.learn.value_gradient import RING
from teleguide.sim.rollout import with_direction
from teleguide.sim.tasks import get_task

OFFSETS_MM = (0, 2, 4, 6, 8, 10, 12, 14, 16, 20, 25)
HEIGHTS_MM = (-2, 0, 2, 5, 8, 12, 16, 20, 30, 50)
BANDS_MM = ((0, 1), (1, 2), (2, 3), (3, 5), (5, 8), (8, 12), (12, 20))


@dataclass(frozen=True)
class Args:
    """Which model; which hold-back settings besides the defaults."""

    task: str  # peg_insert or cup_handover
    model: Path  # a checkpoint with a goal value and a near-term value
    # (threshold, saturation, radius m) triples to compare with the defaults on held-out frames.
    settings: tuple[float, ...] = (0.02, 0.04, 0.005, 0.04, 0.08, 0.01)


def episodes_table(model_dir: Path, inputs: np.ndarray) -> None:
    """Table 1, from the model's training episodes."""
    saved = json.loads((model_dir / "config.json").read_text())
    info, learn = saved["dataset"], saved["learn"]
    dataset = load_dataset(info["root"], labels=info.get("labels"))
    keys = tuple(learn["observation_keys"])
    t = build_transitions(dataset, 25, keys, learn["action_key"], info["train_episodes"])
    x = t.observations[:, inputs].astype(float)
    goes_in = np.zeros(len(x), dtype=bool)
    for e in np.unique(t.episode_index):
        rows = np.flatnonzero(t.episode_index == e)
        z = x[rows, 2]  # the rows of an episode come in frame order
        goes_in[rows] = np.array([z[k : k + 25].min() for k in range(len(z))]) < -0.010
    offset, height = np.linalg.norm(x[:, :2], axis=1), x[:, 2]
    print("Training frames 0-8 mm over the goal, by offset across it\n")
    columns = ("offset (mm)", "frames", "episodes", "10 mm in within 1 s", "fail within 1 s")
    print("| " + " | ".join((*columns, "episode succeeds")) + " |")
    print("|---|---|---|---|---|---|")
    for low, high in BANDS_MM:
        m = (height > 0) & (height < 0.008) & (offset >= low / 1000) & (offset < high / 1000)
        if m.any():
            print(
                f"| {low}-{high} | {m.sum()} | {len(np.unique(t.episode_index[m]))} | "
                f"{goes_in[m].mean():.0%} | {(t.failure_soon[m] > 0).mean():.0%} | "
                f"{(t.rewards[m] > 0).mean():.0%} |"
            )


def peak_table(model: NumpyModel) -> None:
    """Table 2."""
    goal = model.goal_value
    grid = np.linspace(-0.03, 0.03, 121)
    gx, gy = np.meshgrid(grid, grid, indexing="ij")
    print("\nWhere the goal value peaks (offset across the goal, mm)\n")
    print("| height (mm) | peak x, y | value there | value on the goal's axis |")
    print("|---|---|---|---|")
    for h in (0.003, 0.01, 0.03, 0.06):
        points = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, h)], axis=1)
        v = goal.success_of_inputs(points)  # type: ignore[union-attr]
        best = int(v.argmax())
        axis = goal.success_of_inputs(np.array([[0.0, 0.0, h]]))[0]  # type: ignore[union-attr]
        x, y = points[best, :2] * 1000
        print(f"| {h * 1000:.0f} | {x:+.1f}, {y:+.1f} | {v[best]:.3f} | {axis:.3f} |")


def regret_table(model: NumpyModel, radius: float) -> None:
    """Table 3."""
    near = model.near_value
    ring = np.concatenate([radius * RING, np.zeros((len(RING), 1))], axis=1)
    print(f"\nThe near-term value's gain from a {radius * 1000:.0f} mm move across (x 100)\n")
    print("| height (mm) \\ offset (mm) | " + " | ".join(str(o) for o in OFFSETS_MM) + " |")
    print("|---" * (len(OFFSETS_MM) + 1) + "|")
    for h in HEIGHTS_MM:
        cells = []
        for o in OFFSETS_MM:
            p = np.array([[o / 1000 / np.sqrt(2), o / 1000 / np.sqrt(2), h / 1000]])
            v0 = near.success_of_inputs(p)[0]  # type: ignore[union-attr]
            cells.append(f"{100 * (near.success_of_inputs(p + ring).max() - v0):.1f}")  # type: ignore[union-attr]
        print(f"| {h} | " + " | ".join(cells) + " |")


def frames_table(args: Args, model: NumpyModel) -> None:
    """Table 4, on the model's held-out episodes."""
    info = json.loads((args.model / "config.json").read_text())["dataset"]
    dataset = load_dataset(info["root"], labels=info.get("labels"))
    task = get_task(args.task)
    layout = Layout.of(model.observation_keys, task.feature_names())
    obs = np.concatenate(
        [
            observations(dataset.episode(i), model.observation_keys, f"episode {i}")
            for i in info["heldout_episodes"]
        ]
    )
    approach = approach_frames(args.task, layout, obs)
    x = obs[approach.rows].astype(np.float64)
    if len(x) == 0:
        print("\nNo held-out frames in the final approach.")
        return
    held = approach.oracle[:, 2] > 0
    err = approach.goal - approach.part
    on_axis = (-err[:, 2] < 0.015) & (np.linalg.norm(err[:, :2], axis=1) < 0.002)
    base = GuidanceConfig(gradient_hold_back=True, hold_back_value="near")
    triples = [(base.hold_back_threshold, base.hold_back_saturation, base.hold_back_radius)]
    triples += [tuple(args.settings[i : i + 3]) for i in range(0, len(args.settings) - 2, 3)]
    print(f"\nHolding back on {len(x)} held-out final-approach frames (the oracle holds back on "
          f"{held.mean():.0%}; {on_axis.sum()} are near the goal and on its axis)\n")  # fmt: skip
    columns = ("threshold", "saturation", "radius (mm)", "oracle holds back: up (mean mm/s)")
    print("| " + " | ".join((*columns, "elsewhere: up", "near, on the axis: up")) + " |")
    print("|---|---|---|---|---|---|")
    for threshold, saturation, radius in triples:
        config = replace(
            base,
            hold_back_threshold=threshold,
            hold_back_saturation=saturation,
            hold_back_radius=radius,
        )
        direction = with_direction(model, task, config)
        still = np.zeros(direction.act_dim)  # the goal value's slope reads no command
        up = np.array(
            [
                np.abs(
                    direction._held_back(s, direction._gradients(s, still, direction._tools(s))[1])
                ).sum()
                for s in x
            ]
        )
        on = up > 1e-3
        axis = f"{on[on_axis].mean():.0%}" if on_axis.any() else "-"
        print(
            f"| {threshold} | {saturation} | {radius * 1000:.0f} | {on[held].mean():.0%} "
            f"({up[held].mean() * 1000:.1f}) | {on[~held].mean():.0%} | {axis} |"
        )


def main(args: Args) -> None:
    model = NumpyModel.load(args.model)
    if model.goal_value is None or model.near_value is None:
        raise SystemExit(f"{args.model}: needs a goal value and a near-term value")
    print(f"{args.task}, model {args.model}\n")
    episodes_table(args.model, model.goal_value.inputs)
    peak_table(model)
    regret_table(model, GuidanceConfig().hold_back_radius)
    frames_table(args, model)


if __name__ == "__main__":
    main(tyro.cli(Args))
