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

import mujoco
import numpy as np
import tyro

from teleguide.data.schema import action_slices
from teleguide.robot.kinematics import ArmKinematics
from teleguide.sim.rollout import run_episode
from teleguide.sim.scene import SceneConfig
from teleguide.sim.tasks import get_task
from teleguide.sim.tasks.peg_insert import SOCKET_H


@dataclass(frozen=True)
class Args:
    task: str  # peg_insert or cup_handover
    model: Path  # checkpoint directory
    # 40, not fewer: one trial's operator carries its own bias through the whole approach,
    # so the mean over 10 trials moved by tens of mm/s between runs of the same model.
    trials: int = 40
    seed: int = 70_000  # validation operators, never the held-out ones


def _rotate(quat: np.ndarray, v: np.ndarray) -> np.ndarray:
    out = np.zeros(3)
    mujoco.mju_rotVecQuat(out, v, quat)
    return out


def goal_error(task: str, env: np.ndarray, names: list[str]) -> np.ndarray | None:
    """Goal minus held part (m), or None outside the last 7 cm of the approach."""
    at = {n: i for i, n in enumerate(names)}

    def vec(body: str, part: str = "") -> np.ndarray:
        keys = [f"{body}.{part}{a}" for a in ("wxyz" if part else "xyz")]
        return env[[at[k] for k in keys]]

    if task == "peg_insert":
        hole = vec("socket") + _rotate(vec("socket", "q"), np.array([0, 0, SOCKET_H]))
        # Heights are in the world frame: the table top is at SceneConfig.table_height.
        err, lifted = hole - vec("peg"), vec("peg")[2] > SceneConfig().table_height + 0.1
    elif task == "cup_handover":
        err, lifted = vec("target") - vec("cup"), vec("cup")[1] < -0.1  # across the midline
    else:
        raise KeyError(f"no goal geometry for {task!r}; expected peg_insert or cup_handover")
    near = 0.002 < -err[2] < 0.07 and np.linalg.norm(err[:2]) < 0.04
    return err if lifted and near else None


def _toward(velocity: dict[str, np.ndarray], moving, unit: np.ndarray) -> float:
    """mm/s of the held part's lateral velocity along ``unit`` (each arm's joint velocity
    through its tool Jacobian, signed by whether it carries the part or the goal)."""
    v = sum(sign * jacobian @ velocity[side] for sign, jacobian, side in moving)
    return 1000 * float(v @ unit)


def trial(job: tuple[Args, int]) -> tuple[str, list[tuple[float, float]]]:
    args, i = job
    kin = ArmKinematics(SceneConfig().follower)
    names = get_task(args.task).feature_names()
    skill = "intermediate" if i % 2 == 0 else "novice"
    f = run_episode(args.task, "ours", skill, args.seed + i, model=args.model).frames
    command = {s: f[f"action.{s}_joint.vel"] for s in action_slices()}
    suggested = {s: f["assist.a_assist"][:, joints] for s, joints in action_slices().items()}
    # The peg moves relative to a socket the other hand holds; the cup's target is fixed.
    arms = {"peg_insert": (("right", 1), ("left", -1)), "cup_handover": (("right", 1),)}
    rows = []
    for t in range(5, len(f["timestamp"])):
        err = goal_error(args.task, f["environment_state"][t], names)
        if err is None or np.linalg.norm(err[:2]) < 0.0015:
            continue
        unit = err[:2] / np.linalg.norm(err[:2])
        moving = [
            (sign, kin.jacobian(f[f"follower.{s}_joint.pos"][t])[:2], s)
            for s, sign in arms[args.task]
        ]
        actor = {s: suggested[s][t] for s in suggested}
        operator = {s: command[s][t - 5 : t].mean(0) for s in command}
        rows.append(tuple(_toward(v, moving, unit) for v in (actor, operator)))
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
