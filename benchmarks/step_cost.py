"""Where a task's physics step goes: MuJoCo's own timers over whole episodes.

Runs episodes of one task (one core, no rendering) and prints, per episode, the wall
time of its stepping (from the built worlds to the outcome) against the simulated time,
and the follower world's mean microseconds per ``mj_step`` in MuJoCo's pipeline stages
(collision, constraint assembly, projection for the noslip pass, the constraint solve),
with the constraint rows at the end. The leader world and the Python around it are the
difference between the episode's wall time and the follower's steps. The last line
reads ``mean step: <us> us``.

    python benchmarks/step_cost.py --task water_pour --seeds 0 2
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import time

import mujoco

from teleguide.sim.rollout import EpisodeRun, run_episode

T = mujoco.mjtTimer
STAGES = {
    "collision": T.mjTIMER_POS_COLLISION,
    "make": T.mjTIMER_POS_MAKE,
    "project": T.mjTIMER_POS_PROJECT,
    "solve": T.mjTIMER_CONSTRAINT,
}


def step_cost(task: str, method: str, skill: str, seed: int) -> dict[str, float | str]:
    """One episode's outcome, simulated and wall seconds, and the follower world's mean
    microseconds per step, whole (``step``) and by stage, and its rows at the end."""
    built: list[tuple[EpisodeRun, float]] = []

    def setup(run: EpisodeRun) -> None:
        # The clock starts once the worlds are built: compiling them (and a task's
        # once-per-process settling of its particles) is not the episode's stepping.
        built.append((run, time.perf_counter()))

    episode = run_episode(task, method, skill, seed, setup=setup)
    run, started = built[0]
    wall = time.perf_counter() - started
    model, data = run.platform.model, run.platform.data
    steps = max(data.timer[T.mjTIMER_STEP].number, 1)
    cost: dict[str, float | str] = {
        "outcome": episode.outcome.cause or "success",
        "simulated": steps * model.opt.timestep,
        "wall": wall,
        "step": 1e6 * data.timer[T.mjTIMER_STEP].duration / steps,
    }
    for name, timer in STAGES.items():
        cost[name] = 1e6 * data.timer[timer].duration / steps
    cost["rows"] = data.nefc
    return cost


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--task", default="peg_insert")
    parser.add_argument("--method", default="factr")
    parser.add_argument("--skill", default="intermediate")
    parser.add_argument("--seeds", type=int, nargs=2, default=(0, 2), metavar=("FIRST", "END"))
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    print(f"task {args.task}, method {args.method}, skill {args.skill}")
    steps = []
    for seed in range(*args.seeds):
        c = step_cost(args.task, args.method, args.skill, seed)
        stages = ", ".join(f"{name} {c[name]:.0f}" for name in STAGES)
        print(
            f"seed {seed}: {c['outcome']}, simulated {c['simulated']:.1f} s, wall "
            f"{c['wall']:.1f} s ({float(c['simulated']) / float(c['wall']):.1f}x); step "
            f"{c['step']:.0f} us ({stages}); {c['rows']} rows at the end"
        )
        steps.append(float(c["step"]))
    print(f"mean step: {sum(steps) / len(steps):.0f} us")


if __name__ == "__main__":
    main()
