"""Does a direction point where the goal-knowing oracle does? (the agreement table)

For a trained model on ``peg_insert``, ``cup_handover`` or ``pen_uncap`` (its placement):
every direction the model has
(``actor``, and ``chunk`` and ``prior`` where trained with ``--chunk-frames``) and
``value_gradient`` (with the critic's ``Q~``, the failure head's ``1 - p^(H)`` and, where
trained, the goal value of the goal-frame positions alone),
on the final-approach frames of

- the model's own held-out episodes (the operator's recorded command as ``a_tele``), all of
  them, split by outcome, and where the warning is above its alarm;
- *fresh* ``factr`` episodes on seeds of their own, the same splits: frames that no choice
  of a direction's settings has seen;
- a *shifted-goal* split: fresh ``factr`` episodes (validation seeds) whose goal is moved
  along a random axis by twice the half-width of the goal's range in the held-out frames
  plus 1-2 of its standard deviations (uniform), so that it lands 1-2 standard deviations
  or more beyond that range; and, within them, the frames where the oracle points away
  from where the goal usually is (its mean over the held-out frames).

Prints one Markdown table: the pooled mean cosine with its 95% bootstrap interval over
episodes, and the share of frames with a positive cosine, in 3-D and across.

    python benchmarks/direction_agreement.py --task peg_insert --model runs/models/peg_insert
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from multiprocessing import Pool
from pathlib import Path

import numpy as np
import tyro

from teleguide.assist.guidance import GuidanceConfig
from teleguide.data.reader import load_dataset
from teleguide.data.schema import ACTION, action_slices
from teleguide.diagnostics.agreement import (
    Approach,
    approach_frames,
    away_from_usual,
    corrections,
    cosines,
    observations,
    summary,
)
from teleguide.diagnostics.approach import Layout, follower_joints
from teleguide.diagnostics.oracle import relative_velocity
from teleguide.learn.export import NumpyModel
from teleguide.robot.kinematics import ArmKinematics
from teleguide.sim.episode import episode_frames
from teleguide.sim.rollout import run_episode, with_direction
from teleguide.sim.scene import SceneConfig
from teleguide.sim.tasks import get_task
from teleguide.strict_json import finite_or_none


@dataclass(frozen=True)
class Args:
    """Which model, which splits."""

    task: str  # peg_insert, cup_handover or pen_uncap
    model: Path  # checkpoint directory (its config.json names its dataset and held-out split)
    shifted: int = 40  # shifted-goal episodes (0: none)
    seed: int = 60_000  # their seeds: validation operators, never the held-out ones
    # Fresh episodes with the goals where the task puts them, on seeds of their own: frames
    # no choice of a direction's settings has seen (the model's held-out episodes were
    # looked at while the goal value was designed; docs/results/directions.md).
    fresh: int = 40
    fresh_seed: int = 61_000
    draws: int = 2000  # bootstrap resamples
    workers: int = 2
    json: Path | None = None  # also write every row here (what the rescue plot reads)
    # Score only the directions whose labels start with one of these (none: every one).
    only: tuple[str, ...] = ()


@dataclass(frozen=True)
class Split:
    """Frames of one split: observations, commands, episode of each, and the approach."""

    obs: np.ndarray
    actions: np.ndarray
    episodes: np.ndarray
    success: dict[int, bool]
    approach: Approach


def _directions(model: NumpyModel) -> list[tuple[str, str, GuidanceConfig]]:
    """(label, direction, guidance) of every direction to score: the value gradients with
    their vertical part (the rows the docs' tables were first measured with), and the
    default guidance's, across only, where the model has a goal value."""
    base = GuidanceConfig(direction="value_gradient", gradient_value="q", gradient_vertical=True)
    out = [(d, d, replace(base, direction=d)) for d in model.directions]
    out.append(("value_gradient (Q~)", "value_gradient", base))
    out.append(("value_gradient (1 - p^H)", "value_gradient", replace(base, gradient_value="aux")))
    if model.goal_value is not None:
        goal = replace(base, gradient_value="goal")
        out.append(("value_gradient (goal value)", "value_gradient", goal))
        default = GuidanceConfig()
        out.append(("default (goal value, across only)", default.direction, default))
        held_back = replace(default, gradient_hold_back=True)
        out.append(("goal value, across and holding back", default.direction, held_back))
        if model.near_value is not None:
            near = replace(held_back, hold_back_value="near")
            out.append(("goal value across, near-term value holding back", near.direction, near))
    if model.goal_value is not None and model.dynamics is not None:
        lookahead = GuidanceConfig(direction="model")
        out.append(("model (look-ahead, goal value)", "model", lookahead))
    if model.goal_value is not None and model.takeover is not None:
        # The expert's command across (the default), with its vertical part, and from the
        # operators' fitted mean or the command of the moment, with the vertical.
        taken = GuidanceConfig(direction="intervention")
        out.append(("intervention, the expert's command alone, across", "intervention", taken))
        vertical = replace(taken, takeover_vertical=True)
        out.append(("intervention, the expert's command alone", "intervention", vertical))
        for reference, label in (("operators", "the operators' mean"), ("command", "the command")):
            away = replace(vertical, takeover_reference=reference)  # type: ignore[arg-type]
            out.append((f"intervention, from {label}", "intervention", away))
            across = replace(away, takeover_vertical=False)
            out.append((f"intervention, from {label}, across", "intervention", across))
    return out


def heldout_split(args: Args, model: NumpyModel, layout: Layout) -> Split:
    """The model's own held-out episodes."""
    info = json.loads((args.model / "config.json").read_text())["dataset"]
    dataset = load_dataset(info["root"], labels=info.get("labels"))
    obs, actions, episodes, success = [], [], [], {}
    for index in info["heldout_episodes"]:
        frames = dataset.episode(index)
        x = observations(frames, model.observation_keys, f"{dataset.root}, episode {index}")
        obs.append(x)
        actions.append(frames[ACTION].reshape(len(x), -1))
        episodes.append(np.full(len(x), index))
        success[index] = bool(dataset.labels[index].success)
    o, a, e = np.concatenate(obs), np.concatenate(actions), np.concatenate(episodes)
    return Split(o, a, e, success, approach_frames(args.task, layout, o))


def _shifted_episode(job: tuple[str, int, tuple[float, float], tuple[str, ...]]):
    task, seed, shift, keys = job
    skill = "intermediate" if seed % 2 == 0 else "novice"
    episode = run_episode(task, "factr", skill, seed, goal_shift=shift)
    frames = episode_frames(episode)
    return seed, episode.outcome.success, observations(frames, keys, f"seed {seed}"), frames[ACTION]


def fresh_split(args: Args, model: NumpyModel, layout: Layout, held: Split, shifted: bool) -> Split:
    """Fresh episodes: with ``shifted``, the goal beyond the held-out frames' range."""
    goals = held.approach.goal[:, :2]
    centre, half, std = goals.mean(0), 0.5 * np.ptp(goals, axis=0), goals.std(0)
    seed, count = (args.seed, args.shifted) if shifted else (args.fresh_seed, args.fresh)
    rng = np.random.default_rng(seed)
    jobs = []
    for i in range(count):
        axis, sign = int(rng.integers(2)), float(rng.choice([-1.0, 1.0]))
        shift = np.zeros(2)
        if shifted:
            shift[axis] = sign * (2 * half[axis] + rng.uniform(1.0, 2.0) * std[axis])
        jobs.append(
            (args.task, seed + i, (float(shift[0]), float(shift[1])), model.observation_keys)
        )
    with Pool(args.workers) as pool:
        results = pool.map(_shifted_episode, jobs, chunksize=1)
    if shifted:
        print(f"shifted goals: centre {centre.round(4)}, half-width {half.round(4)}, "
              f"std {std.round(4)} m")  # fmt: skip
    obs = np.concatenate([r[2] for r in results])
    actions = np.concatenate([r[3] for r in results])
    episodes = np.concatenate([np.full(len(r[2]), r[0]) for r in results])
    success = {r[0]: bool(r[1]) for r in results}
    return Split(obs, actions, episodes, success, approach_frames(args.task, layout, obs))


def alarm_frames(model: NumpyModel, split: Split, fps: float) -> np.ndarray:
    """Per approach frame, whether the model's warning (smoothed over its episode) is above
    its alarm threshold."""
    warning = model.warning
    if warning is None:
        return np.zeros(len(split.approach.rows), dtype=bool)
    q, p, _ = model.evaluate(split.obs, split.actions)
    cal = model.calibration
    raw = np.asarray(warning.raw(cal.normalise(q), p), dtype=float)
    smoothed = np.empty_like(raw)
    for e in np.unique(split.episodes):
        rows = split.episodes == e
        smoothed[rows] = warning.smooth(raw[rows], fps)
    return smoothed[split.approach.rows] > warning.threshold


def _holding_back(task, layout, kin, obs, correction, approach) -> tuple[float, float, float]:
    """Where the oracle holds back and where it does not: the share of frames whose
    correction moves the part up relative to its goal (by more than 1 mm/s), and the mean
    upward share of its speed where the oracle holds back."""
    slices = action_slices()
    rows = []
    for x, c in zip(obs, correction, strict=True):
        joints = follower_joints(x[layout.state])
        rows.append(relative_velocity(task, kin, joints, {s: c[slices[s]] for s in slices}))
    v = np.array(rows).reshape(-1, 3)
    up, held = v[:, 2] > 1e-3, approach.oracle[:, 2] > 0
    speed = np.linalg.norm(v, axis=1)
    share = np.where(speed > 0, np.maximum(v[:, 2], 0) / np.maximum(speed, 1e-12), 0.0)
    nan = float("nan")
    return (
        float(up[held].mean()) if held.any() else nan,
        float(up[~held].mean()) if (~held).any() else nan,
        float(share[held].mean()) if held.any() else nan,
    )


def _cells(s: dict[str, float]) -> str:
    if s["frames"] == 0:
        return "- | -"
    return f"{s['mean']:+.2f} [{s['low']:+.2f}, {s['high']:+.2f}] | {s['positive']:.0%}"


def main(args: Args) -> None:
    model = NumpyModel.load(args.model)
    names = get_task(args.task).feature_names()
    layout = Layout.of(model.observation_keys, names)
    kin = ArmKinematics(SceneConfig().follower)
    held = heldout_split(args, model, layout)
    splits = {"held-out": held}
    if args.fresh:
        splits["fresh"] = fresh_split(args, model, layout, held, shifted=False)
    if args.shifted:
        splits["shifted goal"] = fresh_split(args, model, layout, held, shifted=True)
    usual = held.approach.goal.mean(0)
    print(
        f"{args.task}, model {args.model}: cosine with the oracle on final-approach frames "
        "(mean [95% interval over episodes] | share > 0)\n"
    )
    print("| direction | split | frames | 3-D | across |")
    print("|---|---|---|---|---|")
    rows, holds = [], []
    for label, direction, config in _directions(model):
        if args.only and not label.startswith(args.only):
            continue
        scorer = with_direction(model, get_task(args.task), config)
        for name, split in splits.items():
            a = split.approach
            if len(a.rows) == 0:
                continue
            obs, act = split.obs[a.rows], split.actions[a.rows]
            c = corrections(scorer, obs, act, direction)
            full, lateral = cosines(args.task, layout, kin, obs, c, a.oracle)
            if config.gradient_hold_back:
                holds.append((label, name, _holding_back(args.task, layout, kin, obs, c, a)))
            ep = split.episodes[a.rows]
            ok = np.array([split.success[int(e)] for e in ep])
            groups = {
                name: np.ones(len(ep), bool),
                f"{name}, successes": ok,
                f"{name}, failures": ~ok,
            }
            if name != "shifted goal":
                groups[f"{name}, warning on"] = alarm_frames(model, split, 25.0)
            else:
                groups[f"{name}, away from the usual goal"] = away_from_usual(a, usual)
            for group, mask in groups.items():
                s3, s2 = (summary(x[mask], ep[mask], args.draws) for x in (full, lateral))
                print(f"| {label} | {group} | {int(mask.sum())} | {_cells(s3)} | {_cells(s2)} |")
                rows.append(
                    {"task": args.task, "direction": label, "split": group, "3d": s3, "across": s2}
                )
    if holds:
        print("\nHolding back: the share of frames where the part is moved up, where the oracle")
        print("holds it back and where it does not, and the upward share of the speed there\n")
        print("| direction | split | oracle holds back: up | elsewhere: up | upward share |")
        print("|---|---|---|---|---|")
        for label, name, (on, off, share) in holds:
            print(f"| {label} | {name} | {on:.0%} | {off:.0%} | {share:.2f} |")
    if args.json is not None:
        args.json.write_text(json.dumps(finite_or_none(rows), indent=1) + "\n")


if __name__ == "__main__":
    main(tyro.cli(Args))
