"""Collection speed: episodes of one task with simulated operators, on one core.

Reports simulated seconds per wall second for the whole collection (episodes written
to a temporary folder, as ``teleguide collect`` does), for each of ``--repeats`` runs of
the same seeds, and their median. The last line reads ``real-time factor: <x>`` (the
median); the goal is 10x or more.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from teleguide.sim.collect import CollectConfig, collect


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--task", default="peg_insert")
    parser.add_argument("--method", default="factr")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--operators", default="mixed")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    print(f"task {args.task}, method {args.method}, operators {args.operators}")
    factors = []
    for repeat in range(args.repeats):
        with tempfile.TemporaryDirectory() as tmp:
            config = CollectConfig(
                task=args.task,
                method=args.method,
                episodes=args.episodes,
                operators=args.operators,
                seed=0,
                out=Path(tmp),
            )
            start = time.perf_counter()
            summary = collect(config, progress=False)
            wall = time.perf_counter() - start
        simulated = summary["simulated_seconds"]
        factors.append(simulated / wall)
        print(
            f"run {repeat + 1}: {summary['episodes']} episodes ({summary['successes']} "
            f"successes), simulated {simulated:.0f} s, wall {wall:.0f} s on one core, "
            f"{wall / summary['episodes']:.2f} s per episode, {factors[-1]:.1f}x"
        )
    print("goal: >= 10x real time (median of the runs)")
    print(f"real-time factor: {float(np.median(factors)):.1f}")


if __name__ == "__main__":
    main()
