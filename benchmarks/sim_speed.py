"""Real-time factor of the bimanual teleoperation loop on one core.

Followers + leaders + gravity compensation + FACTR force feedback + a simulated hand
on each leader, no rendering. Physics alone is timed side by side, so the loop's
Python overhead shows as a ratio. The last line reads ``real-time factor: <x>``.

Then whole episodes of ``--task`` (``--episodes`` of them, seeds from 0, mixed operators,
``factr``, nothing written) run alone and in lockstep, ``--batch`` at a time
(:mod:`teleguide.sim.lockstep`), alternated ``--repeats`` times: both factors, their
ratio, and the microseconds per episode tick that went to the physics, the simulated
operator and the rest (as ``collect_speed.py`` splits them).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import time

import mujoco
import numpy as np

from parts import timed_parts
from teleguide.robot.arm import XARM7_HOME
from teleguide.sim.backend import make_sim_session
from teleguide.sim.lockstep import DEFAULT_BATCH, lockstep_episodes
from teleguide.sim.rollout import EpisodeArgs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per run")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--task", default="peg_insert", help="the episodes' task")
    parser.add_argument("--episodes", type=int, default=16)
    parser.add_argument("--batch", type=int, default=DEFAULT_BATCH, help="episodes in lockstep")
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})

    platform, session = make_sim_session("factr")
    teleop = session.teleop
    q0 = platform.couplings["left"].to_leader(XARM7_HOME)
    phase = {"left": 0.0, "right": 1.3}

    def hands(t, leader, follower):
        for side in ("left", "right"):
            ref = q0 + 0.25 * np.sin(2 * np.pi * 0.4 * t + phase[side])
            tau = 3.0 * (ref - leader[f"{side}_joint.pos"]) - 0.05 * leader[f"{side}_joint.vel"]
            teleop.set_hand_torque(side, tau)

    session.servo_hooks.append(hands)
    session.run(1.0)  # warm-up
    loop_rtf = []
    for _ in range(args.repeats):
        platform.reset()
        session.frames.clear()
        start = time.perf_counter()
        session.run(args.seconds)
        loop_rtf.append(args.seconds / (time.perf_counter() - start))

    n = round(args.seconds / platform.dt)
    physics_rtf = []
    for _ in range(args.repeats):
        platform.reset()
        start = time.perf_counter()
        for _ in range(n):
            mujoco.mj_step(platform.leader_model, platform.leader_data)
            mujoco.mj_step(platform.model, platform.data)
        physics_rtf.append(args.seconds / (time.perf_counter() - start))

    loop, physics = float(np.median(loop_rtf)), float(np.median(physics_rtf))
    tick_us = 1e6 * platform.dt / loop
    print(
        f"servo period: {platform.dt * 1e3:.1f} ms, simulated {args.seconds:.0f} s x {args.repeats}"
    )
    print(f"physics only (both worlds): {physics:.1f}x real time")
    print(f"full loop per servo tick: {tick_us:.1f} us")
    print(f"loop / physics-only speed: {loop / physics:.2f}")
    print("goal: >= 15x real time")
    compare_batches(args, platform.dt)
    print(f"real-time factor: {loop:.1f}")


def compare_batches(args: argparse.Namespace, dt: float) -> None:
    """Whole episodes alone and in lockstep, alternated; medians and the split."""
    jobs = [EpisodeArgs(args.task, "factr", "mixed", i) for i in range(args.episodes)]
    factors: dict[int, list[float]] = {1: [], args.batch: []}
    for _ in range(args.repeats):
        for batch in factors:
            with timed_parts() as spent:
                start = time.perf_counter()
                episodes = [e for _, e in lockstep_episodes(jobs, batch)]
                wall = time.perf_counter() - start
            simulated = sum(e.outcome.time for e in episodes)
            factors[batch].append(simulated / wall)
            split = {**spent, "rest": wall - sum(spent.values())}
            ticks = simulated / dt
            where = ", ".join(f"{k} {v / ticks * 1e6:.0f}" for k, v in split.items())
            print(
                f"{args.task}, {len(jobs)} episodes in lockstep, batch {batch}: "
                f"{simulated / wall:.1f}x; us per episode tick: {where}"
            )
    alone, together = (float(np.median(f)) for f in factors.values())
    print(f"{args.task} episodes, batch 1: {alone:.1f}x, batch {args.batch}: {together:.1f}x")
    print(f"batch {args.batch} over batch 1: {together / alone:.2f}")


if __name__ == "__main__":
    main()
