"""Does the critic score a motion toward the goal above one away from it? (peg, cup)

The actor follows the critic's action gradient, so it can only learn a correction the
critic ranks; the chunk direction (``--critic chunk``) takes whichever candidate its chunk
critic ranks first, so the same question decides whether its direction can be trusted.
Over the final approach in the checkpoint's own held-out episodes, this adds a lateral
tool velocity of ``speed`` toward the goal to the operator's recorded command, and as
much away from it, and reports the critic's score difference (toward - away), in units
of Q and as a fraction of the spread of Q over those frames. The actor's suggestion and
the operator's command are projected on the same direction, as in actor_direction.py,
and a linear fit says how much of the commands the state alone predicts.

    python examples/critic_preference.py --task peg_insert --model runs/models/peg_insert
    python examples/critic_preference.py --task peg_insert --model runs/chunk/models/peg_insert \
        --critic chunk
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import tyro

from teleguide.data.reader import Dataset, load_dataset
from teleguide.data.schema import ACTION, ENVIRONMENT, STATE, action_slices
from teleguide.diagnostics.approach import (
    MIN_OFFSET,
    follower_joints,
    goal_error,
    joints_for,
    lateral_jacobians,
    lateral_velocity,
)
from teleguide.learn.export import NumpyModel
from teleguide.robot.kinematics import ArmKinematics
from teleguide.sim.scene import SceneConfig
from teleguide.sim.tasks import get_task


@dataclass(frozen=True)
class Args:
    """Which model to probe, and how hard to push."""

    task: str  # peg_insert or cup_handover
    model: Path  # checkpoint directory; its config names its dataset and held-out split
    speed: float = 0.01  # m/s of lateral tool velocity added toward and away from the goal
    # "step": the critic Q(s, a) of one command, and the actor; "chunk": the chunk critic's
    # success logit of a chunk action (the command held), and the chunk direction's choice.
    critic: Literal["step", "chunk"] = "step"


def split(args: Args) -> tuple[Dataset, list[int], list[int]]:
    """The checkpoint's dataset, and its training and held-out episodes."""
    info = json.loads((Path(args.model) / "config.json").read_text())["dataset"]
    return load_dataset(info["root"]), info["train_episodes"], info["heldout_episodes"]


def preference(args: Args, dataset: Dataset, heldout: list[int]) -> np.ndarray:
    """Rows of (Q toward - Q away, Q of the command, actor and operator toward the goal
    in mm/s, 1 where the direction is the operator's command), one per held-out frame in
    the final approach."""
    model = NumpyModel.load(args.model)
    kin = ArmKinematics(SceneConfig().follower)
    features = get_task(args.task).feature_names()
    rows = []
    for e in heldout:
        f = dataset.episode(e)
        observed = np.concatenate([f[k] for k in model.observation_keys], axis=1)
        for s_t, env, a, obs in zip(f[STATE], f[ENVIRONMENT], f[ACTION], observed, strict=True):
            err = goal_error(args.task, env, features)
            if err is None or np.linalg.norm(err[:2]) < MIN_OFFSET:
                continue
            unit = err[:2] / np.linalg.norm(err[:2])
            moving = lateral_jacobians(args.task, kin, follower_joints(s_t))
            push = np.zeros_like(a)
            for side, step in joints_for(moving, unit * args.speed).items():
                push[action_slices()[side]] = step
            s = np.repeat(obs[None], 3, axis=0)
            actions = np.stack([a, a + push, a - push])
            if args.critic == "chunk":
                q = model.chunk_success(s, actions)
                _, _, pi = model.evaluate(s[:1], a[None], failure=False, direction="chunk")
            else:
                q, _, pi = model.evaluate(s, actions, failure=False)

            def toward(action: np.ndarray, moving=moving, unit=unit) -> float:
                per_arm = {side: action[joints] for side, joints in action_slices().items()}
                return 1000 * float(lateral_velocity(moving, per_arm) @ unit)

            # Whether the direction is the operator's own command (the chunk direction's
            # first candidate; the actor's output never is, exactly).
            kept = float(np.allclose(pi[0], model.clip_action(a[None])[0], atol=1e-5))
            rows.append((q[1] - q[2], q[0], toward(pi[0]), toward(a), kept))
    return np.array(rows).reshape(-1, 5)


def linear_share(x: np.ndarray, y: np.ndarray, x_held: np.ndarray, y_held: np.ndarray) -> float:
    """Mean over the columns of ``y`` of the variance a ridge-regularised linear fit on
    ``(x, y)`` explains on ``(x_held, y_held)`` (1: all of it; 0 or less: none)."""
    mean, std = x.mean(0), x.std(0) + 1e-6
    design = np.c_[(x - mean) / std, np.ones(len(x))]
    w = np.linalg.solve(design.T @ design + 1e-3 * np.eye(design.shape[1]), design.T @ y)
    residual = y_held - np.c_[(x_held - mean) / std, np.ones(len(x_held))] @ w
    return float(np.mean(1.0 - residual.var(0) / y_held.var(0)))


def explained_by_state(dataset: Dataset, train: list[int], heldout: list[int]) -> float:
    """Share of a joint-velocity command's variance that a linear fit from the state
    explains on the held-out episodes (fitted on the training ones): near 1, each command
    is close to a function of the state, and the data hold few other actions to rank."""
    joints = np.concatenate([np.arange(s.start, s.stop) for s in action_slices().values()])

    def stack(episodes: list[int]) -> tuple[np.ndarray, np.ndarray]:
        frames = [dataset.episode(e) for e in episodes]
        x = np.concatenate([np.concatenate([f[STATE], f[ENVIRONMENT]], 1) for f in frames])
        return x, np.concatenate([f[ACTION][:, joints] for f in frames])

    return linear_share(*stack(train), *stack(heldout))


def main(args: Args) -> None:
    """Print the critic's preference, the actor's and operator's speeds, and the share."""
    dataset, train, heldout = split(args)
    rows = preference(args, dataset, heldout)
    if not len(rows):
        print("no held-out frames in the approach window")
        return
    gap, q = rows[:, 0], rows[:, 1]
    print(f"{args.task}: {len(rows)} held-out frames in the final approach")
    name = "Q" if args.critic == "step" else "chunk success logit"
    print(f"{name}(toward) - {name}(away), {1000 * args.speed:g} mm/s each way: {gap.mean():+.3f}")
    print(f"  as a fraction of the spread (std) of {name} there: {gap.mean() / q.std():+.4f}")
    print(f"  frames where toward scores higher: {np.mean(gap > 0):.2f}")
    direction = "actor" if args.critic == "step" else "chunk direction"
    print(f"toward the goal, {direction}: {rows[:, 2].mean():+.1f} mm/s")
    print(f"toward the goal, operator: {rows[:, 3].mean():+.1f} mm/s")
    if args.critic == "chunk":
        print(
            "frames where the chunk direction keeps the operator's command: "
            f"{rows[:, 4].mean():.2f}"
        )
    explained = explained_by_state(dataset, train, heldout)
    print(f"variance of a joint command explained by the state (mean): {explained:.2f}")


if __name__ == "__main__":
    main(tyro.cli(Args))
