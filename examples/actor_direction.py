"""Does the actor point the held part toward its goal? (peg over the hole, cup over its target)

Runs ``ours`` on validation operators and, in the last centimetres of the approach, projects
the follower tool velocity that the actor suggests, and the operator's own command (averaged
over 0.2 s, which removes most tremor), onto the lateral error that would fail the task.
Positive: toward the goal, in mm/s. A guidance that points the wrong way cannot help.

    python examples/actor_direction.py --task peg_insert --model runs/models/peg_insert
"""

from __future__ import annotations

from dataclasses import dataclass
from multiprocessing import Pool
from pathlib import Path

import numpy as np
import tyro

from teleguide.data.schema import action_slices
from teleguide.diagnostics.approach import (
    MIN_OFFSET,
    goal_error,
    lateral_jacobians,
    lateral_velocity,
)
from teleguide.robot.kinematics import ArmKinematics
from teleguide.sim.rollout import run_episode
from teleguide.sim.scene import SceneConfig
from teleguide.sim.tasks import get_task


@dataclass(frozen=True)
class Args:
    """Which model to measure, on how many validation trials."""

    task: str  # peg_insert or cup_handover
    model: Path  # checkpoint directory
    # 40, not fewer: one trial's operator carries its own bias through the whole approach,
    # so the mean over 10 trials moved by tens of mm/s between runs of the same model.
    trials: int = 40
    seed: int = 70_000  # validation operators, never the held-out ones


def trial(job: tuple[Args, int]) -> tuple[str, list[tuple[float, float]]]:
    """One guided validation trial: its skill, and (actor, operator) speeds toward the
    goal in mm/s for each frame of the final approach."""
    args, i = job
    kin = ArmKinematics(SceneConfig().follower)
    names = get_task(args.task).feature_names()
    skill = "intermediate" if i % 2 == 0 else "novice"
    f = run_episode(args.task, "ours", skill, args.seed + i, model=args.model).frames
    command = {s: f[f"action.{s}_joint.vel"] for s in action_slices()}
    suggested = {s: f["assist.a_assist"][:, joints] for s, joints in action_slices().items()}
    rows = []
    for t in range(5, len(f["timestamp"])):
        err = goal_error(args.task, f["environment_state"][t], names)
        if err is None or np.linalg.norm(err[:2]) < MIN_OFFSET:
            continue
        unit = err[:2] / np.linalg.norm(err[:2])
        joints = {s: f[f"follower.{s}_joint.pos"][t] for s in command}
        moving = lateral_jacobians(args.task, kin, joints)
        actor = {s: suggested[s][t] for s in suggested}
        operator = {s: command[s][t - 5 : t].mean(0) for s in command}
        rows.append(
            tuple(1000 * float(lateral_velocity(moving, v) @ unit) for v in (actor, operator))
        )
    return skill, rows


def pooled_mean_and_error(per_trial: list[np.ndarray], resamples: int = 1000) -> np.ndarray:
    """Mean over all frames of each column, and its standard error from resampling whole
    trials (frames of one trial are not independent of each other)."""
    kept = [r for r in per_trial if len(r)]
    rng = np.random.default_rng(0)
    means = [
        np.concatenate([kept[i] for i in rng.integers(len(kept), size=len(kept))]).mean(0)
        for _ in range(resamples)
    ]
    return np.stack([np.concatenate(kept).mean(0), np.std(means, axis=0)])


def main(args: Args) -> None:
    """Run the trials and print both speeds, each with its standard error."""
    with Pool(2) as pool:
        results = pool.map(trial, [(args, i) for i in range(args.trials)])
    per_trial = [np.array(trial_rows).reshape(-1, 2) for _, trial_rows in results]
    frames = sum(len(r) for r in per_trial)
    if not frames:
        print("no frames in the approach window")
        return
    (actor, operator), (actor_se, operator_se) = pooled_mean_and_error(per_trial)
    print(f"{args.task}: {frames} frames in the last 7 cm of {args.trials} trials")
    print(f"toward the goal, actor:    {actor:+.1f} +- {actor_se:.1f} mm/s")
    print(f"toward the goal, operator: {operator:+.1f} +- {operator_se:.1f} mm/s")


if __name__ == "__main__":
    main(tyro.cli(Args))
