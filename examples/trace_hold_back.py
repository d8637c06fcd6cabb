"""One trial, frame by frame: how far the part is over and across its goal, what the oracle
asks, and what the guidance's direction asks (its lift and its speed across, and the cosine
of its move across with the oracle's), with the operator's own vertical speed.

    python examples/trace_hold_back.py --seed 70001 --model runs/models/peg_insert \
        --guidance.gradient-hold-back --guidance.hold-back-value near
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tyro

from teleguide.assist.guidance import GuidanceConfig
from teleguide.data.schema import ACTION, action_slices
from teleguide.diagnostics.agreement import observations
from teleguide.diagnostics.approach import Layout, follower_joints, goal_error
from teleguide.diagnostics.oracle import oracle_velocity, relative_velocity
from teleguide.learn.export import NumpyModel
from teleguide.robot.kinematics import ArmKinematics
from teleguide.sim.episode import episode_frames
from teleguide.sim.rollout import run_episode, with_direction
from teleguide.sim.tasks import get_task


@dataclass(frozen=True)
class Args:
    """Which trial, which model and guidance."""

    seed: int  # the trial's seed (even: an intermediate operator, odd: a novice, as evaluate)
    model: Path
    task: str = "peg_insert"  # one with an oracle: peg_insert, cup_handover, pen_uncap
    method: str = "ours"
    guidance: GuidanceConfig = GuidanceConfig()
    every: int = 3  # print every this many frames
    time_limit: float = 60.0  # s, as the evaluation protocol


def main(args: Args) -> None:
    task = get_task(args.task)
    model = NumpyModel.load(args.model)
    skill = "intermediate" if args.seed % 2 == 0 else "novice"
    episode = run_episode(
        args.task, args.method, skill, args.seed, model=model, guidance=args.guidance,
        time_limit=args.time_limit,
    )  # fmt: skip
    print(f"{args.task} seed {args.seed} ({skill}), {args.method}: {episode.outcome.cause} "
          f"at {episode.outcome.time:.2f} s")  # fmt: skip
    frames = episode_frames(episode)
    layout = Layout.of(model.observation_keys, task.feature_names())
    names = list(layout.names)
    obs = observations(frames, model.observation_keys, f"seed {args.seed}")
    direction = with_direction(model, task, args.guidance)
    kin, slices = ArmKinematics(), action_slices()
    print("| t (s) | over (mm) | across (mm) | oracle up (mm/s) | lift (mm/s) | across (mm/s) "
          "| cosine across | operator's vertical (mm/s) |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for i in range(0, len(obs), args.every):
        features = obs[i][layout.environment]
        err = goal_error(args.task, features, names, window=0.10, floor=-0.03)
        if err is None:
            continue  # outside the final approach, as the closed-loop oracle's
        oracle = oracle_velocity(args.task, features, names, window=0.10, floor=-0.03)
        a = frames[ACTION][i]
        c = direction.evaluate(obs[i][None], a[None], False, args.guidance.direction)[2][0] - a
        joints = follower_joints(obs[i][layout.state])
        v = relative_velocity(args.task, kin, joints, {s: c[slices[s]] for s in slices})
        own = relative_velocity(args.task, kin, joints, {s: a[slices[s]] for s in slices})
        norms = np.linalg.norm(v[:2]) * np.linalg.norm(oracle[:2])  # type: ignore[index]
        cosine = float(v[:2] @ oracle[:2]) / norms if norms > 0 else float("nan")  # type: ignore[index]
        print(f"| {i / 25:.2f} | {-err[2] * 1000:.1f} | {np.linalg.norm(err[:2]) * 1000:.1f} | "
              f"{oracle[2] * 1000:.1f} | {v[2] * 1000:.1f} | {np.linalg.norm(v[:2]) * 1000:.1f} | "  # type: ignore[index]
              f"{cosine:+.2f} | {own[2] * 1000:.1f} |")  # fmt: skip


if __name__ == "__main__":
    main(tyro.cli(Args))
