"""Collection speed: episodes of one task with simulated operators, on one core.

Reports simulated seconds per wall second for the whole collection (episodes written
to a temporary folder, as ``teleguide collect`` does). The last line reads
``real-time factor: <x>``; the goal is 10x or more.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import tempfile
import time
from pathlib import Path

from teleguide.sim.collect import CollectConfig, collect


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--task", default="peg_insert")
    parser.add_argument("--method", default="factr")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--operators", default="mixed")
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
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
    print(f"task {args.task}, method {args.method}, operators {args.operators}")
    print(f"episodes: {summary['episodes']} ({summary['successes']} successes)")
    print(f"simulated: {simulated:.0f} s, wall: {wall:.0f} s on one core")
    print(f"wall per episode: {wall / summary['episodes']:.2f} s")
    print("goal: >= 10x real time")
    print(f"real-time factor: {simulated / wall:.1f}")


if __name__ == "__main__":
    main()
