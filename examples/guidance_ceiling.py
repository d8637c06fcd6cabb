"""How much could the guidance help if its direction were right? (peg over the hole, cup
over its target)

Runs ``factr`` and ``ours`` on validation operators. Here ``ours`` keeps the trained critic's
intensity but takes its direction from an actor that knows the goal: the operator's own
command plus a lateral correction toward the true goal, proportional to the offset and
capped. With gain 0 the guidance only renders the operator's own command back; the gap
between gain 0 and a gain above it is what a perfect actor could add, at each velocity
gain ``K_max`` of the rendering. A learned actor can only do worse.

    python examples/guidance_ceiling.py --task peg_insert --model runs/models/peg_insert
"""

from __future__ import annotations

from dataclasses import dataclass
from multiprocessing import Pool
from pathlib import Path

import numpy as np
import tyro

from teleguide.assist.guidance import GuidanceConfig
from teleguide.data.schema import action_slices, state_names
from teleguide.diagnostics.approach import (
    follower_joints,
    goal_error,
    joints_for,
    lateral_jacobians,
)
from teleguide.learn.export import NumpyModel
from teleguide.robot.kinematics import ArmKinematics
from teleguide.sim.rollout import run_episode
from teleguide.sim.scene import SceneConfig
from teleguide.sim.tasks import get_task


@dataclass(frozen=True)
class Args:
    """Which critic, which gains, and the goal-seeking actor's correction."""

    task: str  # peg_insert or cup_handover
    model: Path  # checkpoint directory: its critic sets the intensity
    trials: int = 40
    seed: int = 70_000  # validation operators, never the held-out ones
    k_max: tuple[float, ...] = (1.0, 15.0)  # Nm s/rad, velocity gains to compare
    gain: float = 6.0  # 1/s, lateral correction per metre of offset
    cap: float = 0.03  # m/s, largest correction
    window: float = 0.10  # m above the goal where the correction starts
    floor: float = -0.03  # m, where it stops: 3 cm into the hole, where a peg jams
    fixed_g: float | None = None  # a constant intensity instead of the critic's
    tau_g: float | None = None  # the intensity's threshold on Q~; None: the calibrated one


class GoalSeekingActor:
    """A trained model's critic, with an actor that knows the goal from the features:
    ``a = a_tele + J^+ v``, ``v = gain * offset`` capped at ``cap`` (split over the arms
    that carry the part or the goal)."""

    def __init__(
        self,
        model: NumpyModel,
        task: str,
        gain: float,
        cap: float,
        window: float = 0.10,
        floor: float = -0.03,
    ):
        self.model, self.task, self.gain, self.cap = model, task, gain, cap
        self.window, self.floor = window, floor
        self.calibration, self.warning = model.calibration, model.warning
        self.obs_dim, self.act_dim = model.obs_dim, model.act_dim
        self.observation_keys = model.observation_keys
        self.directions = ("actor",)
        self.kin = ArmKinematics(SceneConfig().follower)
        self._n_state = len(state_names())
        self._features = get_task(task).feature_names()

    def correction(self, s: np.ndarray) -> np.ndarray:
        """Joint-velocity correction (action units) for one raw observation."""
        out = np.zeros(self.act_dim)
        features = s[self._n_state : self._n_state + len(self._features)]
        err = goal_error(self.task, features, self._features, self.window, self.floor)
        if err is None:
            return out
        v = self.gain * err[:2]
        v *= min(1.0, self.cap / max(float(np.linalg.norm(v)), 1e-12))
        moving = lateral_jacobians(self.task, self.kin, follower_joints(s[: self._n_state]))
        for side, step in joints_for(moving, v).items():
            out[action_slices()[side]] += step
        return out

    def evaluate(
        self, s: np.ndarray, a: np.ndarray, failure: bool = True, direction: str = "actor"
    ):
        """The critic's score of ``a`` and the goal-seeking action (batch first)."""
        q, p, _ = self.model.evaluate(s, a, failure)
        act = np.asarray(a, dtype=np.float64) + np.stack([self.correction(x) for x in s])
        return q, p, act


def trial(job: tuple[Args, str, float, float, int]) -> tuple[str, str, float, float, float]:
    """One validation trial: (configuration, cause, end time, and over the final approach
    the mean intensity and the mean of the largest joint's guidance torque in Nm; NaN for
    factr or when it never got there)."""
    args, name, k_max, gain, i = job
    skill = "intermediate" if i % 2 == 0 else "novice"
    if name == "factr":
        episode = run_episode(args.task, "factr", skill, args.seed + i)
        return name, episode.outcome.cause, episode.outcome.time, np.nan, np.nan
    model = NumpyModel.load(args.model)
    actor = GoalSeekingActor(model, args.task, gain, args.cap, args.window, args.floor)
    guidance = GuidanceConfig(
        K_max=k_max, fixed_g=args.fixed_g, tau_g=args.tau_g, direction="actor"
    )
    episode = run_episode(args.task, "ours", skill, args.seed + i, model=actor, guidance=guidance)
    f, names = episode.frames, get_task(args.task).feature_names()
    near = [
        goal_error(args.task, e, names, args.window, args.floor) is not None
        for e in f["environment_state"]
    ]
    near = np.array(near, dtype=bool)
    if not near.any():
        return name, episode.outcome.cause, episode.outcome.time, np.nan, np.nan
    g, torque = f["assist.g"][near], np.abs(f["assist.tau_guide"][near]).max(axis=1)
    return name, episode.outcome.cause, episode.outcome.time, float(g.mean()), float(torque.mean())


def main(args: Args) -> None:
    """Run factr and each configuration on the same trials and print the table."""
    configs = [("factr", 0.0, 0.0)]
    for k in args.k_max:
        configs += [(f"K_max {k:g}, gain {g:g}", k, g) for g in (0.0, args.gain)]
    jobs = [(args, name, k, g, i) for name, k, g in configs for i in range(args.trials)]
    with Pool(2) as pool:
        results = pool.map(trial, jobs, chunksize=1)
    intensity = "critic's" if args.fixed_g is None else f"fixed at {args.fixed_g:g}"
    if args.fixed_g is None and args.tau_g is not None:
        intensity += f", threshold {args.tau_g:g}"
    print(f"{args.task}, {args.trials} validation trials from seed {args.seed}, g {intensity}")
    # Paired: the mean time difference to factr over the trials both completed, which a
    # mean over successes mixes with which trials succeeded.
    print(
        "| configuration | success | mean time (s) | paired (s) | g in the approach "
        "| peak torque there (Nm) | failures |"
    )
    print("|---|---|---|---|---|---|---|")
    done = {
        i: t
        for (_, n, _, _, i), (_, c, t, _, _) in zip(jobs, results, strict=True)
        if n == "factr" and c == "success"
    }
    for name, _, _ in configs:
        rows = [(cause, t) for n, cause, t, _, _ in results if n == name]
        both = [t - done[i] for i, (c, t) in enumerate(rows) if c == "success" and i in done]
        paired = f"{np.mean(both):+.2f}" if both else "-"
        g = [x for n, _, _, x, _ in results if n == name and np.isfinite(x)]
        torque = [x for n, _, _, _, x in results if n == name and np.isfinite(x)]
        times = [t for cause, t in rows if cause == "success"]
        causes = sorted({c for c, _ in rows if c != "success"})
        failures = ", ".join(f"{c} {sum(r == c for r, _ in rows)}" for c in causes)
        mean = f"{np.mean(times):.2f}" if times else "-"
        g_mean = f"{np.mean(g):.2f}" if g else "-"
        torque_mean = f"{np.mean(torque):.3f}" if torque else "-"
        cells = [name, f"{len(times)}/{len(rows)}", mean, paired, g_mean, torque_mean, failures]
        print("| " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main(tyro.cli(Args))
