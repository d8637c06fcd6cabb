"""Collection speed: episodes of one task with simulated operators, on one core.

Reports simulated seconds per wall second for the whole collection (episodes written
to a temporary folder, as ``teleguide collect`` does), for each of ``--repeats`` runs of
the same seeds, and their median. The last line reads ``real-time factor: <x>`` (the
median); the goal is 10x or more for ``peg_insert`` (the default) and 5x or more for
every other task (particles and cloth included).

With ``--cameras front --image-size 128x96`` each repeat runs the same seeds twice,
without images and then rendering and encoding those cameras into video features, and
prints both factors and their ratio; the last two lines read ``real-time factor without
images: <x>`` and ``real-time factor with images: <y>``.

With ``--backend ray`` each repeat runs the same seeds on the process pool and on a local
Ray cluster, ``--workers`` processes each (all the machine's cores by default), alternated;
it prints the cluster's start-up time, both factors and Ray's throughput as a share of the
pool's (the goal: within 15%). The last line reads ``ray throughput over pool: <x>``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import tempfile
import time
from dataclasses import replace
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
    parser.add_argument("--cameras", nargs="*", default=[], help="e.g. front left_wrist")
    parser.add_argument("--image-size", type=image_size, default=(128, 96), help="WxH")
    parser.add_argument(
        "--backend", choices=("pool", "ray"), default="pool", help="ray: pool and Ray side by side"
    )
    parser.add_argument("--workers", type=int, default=len(os.sched_getaffinity(0)))
    args = parser.parse_args()
    if args.backend == "ray":
        compare_backends(args)
        return
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    print(f"task {args.task}, method {args.method}, operators {args.operators}")
    base = _config(args, image_size=args.image_size)
    settings = {"": base}
    if args.cameras:
        width, height = args.image_size
        label = f"with {' '.join(args.cameras)} at {width}x{height}"
        settings = {"without images": base, label: replace(base, cameras=tuple(args.cameras))}
    factors = _alternate(settings, args.repeats)
    goal = 10 if args.task == "peg_insert" else 5
    print(f"goal: >= {goal}x real time (median of the runs)")
    if not args.cameras:
        print(f"real-time factor: {float(np.median(factors[''])):.1f}")
        return
    without, with_images = (float(np.median(f)) for f in factors.values())
    print(f"images cost {without / with_images:.2f}x the wall time of the same collection")
    print(f"real-time factor without images: {without:.1f}")
    print(f"real-time factor with images: {with_images:.1f}")


def compare_backends(args: argparse.Namespace) -> None:
    """The same collection on the process pool and on a local Ray cluster, alternated."""
    from teleguide.sim.workers import connect_ray

    base = _config(args, workers=args.workers)
    start = time.perf_counter()
    connect_ray("local", args.workers)
    print(f"ray start-up: {time.perf_counter() - start:.1f} s (a local cluster of {args.workers})")
    factors = _alternate({"pool": base, "ray": replace(base, backend="ray")}, args.repeats)
    pool, ray = (float(np.median(f)) for f in factors.values())
    print(f"real-time factor, pool: {pool:.1f}")
    print(f"real-time factor, ray: {ray:.1f}")
    print(f"ray throughput over pool: {ray / pool:.2f}")


def _config(args: argparse.Namespace, **changes) -> CollectConfig:
    """The collection the command line asks for, seeds from 0."""
    return CollectConfig(
        task=args.task,
        method=args.method,
        episodes=args.episodes,
        operators=args.operators,
        seed=0,
        **changes,
    )


def _alternate(settings: dict[str, CollectConfig], repeats: int) -> dict[str, list[float]]:
    """Each setting's real-time factor per repeat, the settings alternated within each
    repeat so that all see the same machine."""
    factors: dict[str, list[float]] = {name: [] for name in settings}
    for repeat in range(repeats):
        for name, config in settings.items():
            factors[name].append(run(config, f"run {repeat + 1}{', ' if name else ''}{name}"))
    return factors


def image_size(text: str) -> tuple[int, int]:
    """``128x96`` as (width, height)."""
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"image size is WxH, e.g. 128x96; got {text!r}") from None
    return width, height


def run(config: CollectConfig, name: str) -> float:
    """Collect once into a temporary folder; print and return the real-time factor."""
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        summary = collect(replace(config, out=Path(tmp)), progress=False)
        wall = time.perf_counter() - start
    simulated = summary["simulated_seconds"]
    print(
        f"{name}: {summary['episodes']} episodes ({summary['successes']} successes), "
        f"simulated {simulated:.0f} s, wall {wall:.0f} s on {config.workers} worker(s), "
        f"{wall / summary['episodes']:.2f} s per episode, {simulated / wall:.1f}x"
    )
    return simulated / wall


if __name__ == "__main__":
    main()
