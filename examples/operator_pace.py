"""What the operator sees of its own tool under each method, and the careful pace it takes.

One episode per method, the same operator and initial state (one seed): over the servo
ticks spent in careful segments (``speed_scale`` < 1), the mean per-axis uncertainty the
operator perceives of its tool (mm: the look-to-look scatter and recent size of the
error between where it sees the tool and where it meant it) and its mean pace factor
(1 = the script's speed), both hands together; then the episode's outcome. The
operator never reads the method: a difference here is what it sees.

    .venv/bin/python examples/operator_pace.py --task peg_insert --skill novice --seed 10000
"""

from __future__ import annotations

import argparse

import numpy as np

from teleguide.sim.rollout import EpisodeRun, run_episode


def careful_pace(task: str, method: str, skill: str, seed: int) -> tuple[float, float, str]:
    """Mean perceived uncertainty (mm) and pace factor in careful segments, and how the
    episode ended."""
    seen: list[float] = []
    pace: list[float] = []

    def setup(run: EpisodeRun) -> None:
        def watch(t, leader, follower) -> None:
            for arm in run.hands.arms:
                if arm.index >= 0 and not arm.done and arm.waypoint.speed_scale < 1.0:
                    seen.append(1000 * arm.careful.uncertainty)
                    pace.append(arm.careful.factor)

        run.session.servo_hooks.append(watch)

    episode = run_episode(task, method, skill, seed, setup=setup)
    outcome = f"{episode.outcome.cause} at {episode.outcome.time:.1f} s, {episode.attempts} att."
    return float(np.mean(seen)), float(np.mean(pace)), outcome


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--task", default="peg_insert")
    parser.add_argument("--skill", default="novice")
    parser.add_argument("--seed", type=int, default=10_000)
    parser.add_argument("--methods", nargs="+", default=["human", "gello", "vr", "factr"])
    args = parser.parse_args(argv)
    print(f"{args.task}, {args.skill}, seed {args.seed}")
    print("| method | perceived uncertainty (mm) | careful pace | episode |")
    print("|---|---|---|---|")
    for method in args.methods:
        seen, pace, outcome = careful_pace(args.task, method, args.skill, args.seed)
        print(f"| {method} | {seen:.1f} | {pace:.2f} | {outcome} |")


if __name__ == "__main__":
    main()
