"""Collection speed: episodes of one task with simulated operators, on one core.

Reports simulated seconds per wall second for the whole collection (episodes written
to a temporary folder, as ``teleguide collect`` does), for each of ``--repeats`` runs of
the same seeds, and their median. Each repeat runs the seeds alone (batch 1) and then in
lockstep, ``--batch`` at a time (:mod:`teleguide.sim.lockstep`; the same episodes), and
prints both factors, their ratio, and where the wall time of each went, in microseconds
per episode tick: the physics (both worlds' steps and the contact torque), the simulated
operator (its eyes and its plans), the dataset's writing and the rest (the servo path's
Python and NumPy, the policy-rate frames and checks). With ``--memory`` it also
measures, in fresh processes, the resident memory of a batch against one episode alone,
per episode. The last line reads
``real-time factor: <x>`` (the median in lockstep; alone where ``--batch 1``). The goal
(issue 36): 25x or more in lockstep on ``peg_insert``, and 2x batch 1.

``--task all`` runs every registered task in turn, each with ``--episodes`` episodes.

With ``--cameras front --image-size 128x96`` each repeat runs the same seeds twice,
without images and then rendering and encoding those cameras into video features, and
prints both factors and their ratio; the last two lines read ``real-time factor without
images: <x>`` and ``real-time factor with images: <y>`` (episodes alone: lockstep renders
no cameras).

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
import multiprocessing as mp
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from parts import timed_parts
from teleguide.sim.collect import CollectConfig, collect
from teleguide.sim.lockstep import DEFAULT_BATCH, Lockstep
from teleguide.sim.rollout import EpisodeArgs
from teleguide.sim.tasks import TASKS
from teleguide.teleop.session import SessionConfig


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--task", default="peg_insert", help="a task, or all")
    parser.add_argument("--method", default="factr")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--operators", default="mixed")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--batch", type=int, default=DEFAULT_BATCH, help="episodes in lockstep")
    parser.add_argument("--memory", action="store_true", help="peak memory per episode too")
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
    if args.cameras:
        compare_cameras(args)
        return
    tasks = sorted(TASKS) if args.task == "all" else [args.task]
    factor = 0.0
    for task in tasks:
        factor = compare_batches(_config(args, task=task, batch=1), args)
    print(f"real-time factor: {factor:.1f}")


def compare_batches(base: CollectConfig, args: argparse.Namespace) -> float:
    """The seeds alone and in lockstep, alternated within each repeat; the median factor
    in lockstep (alone with ``--batch 1``)."""
    print(f"task {base.task}, method {base.method}, operators {base.operators}, one core")
    settings = {"batch 1": base}
    if args.batch > 1:
        settings[f"batch {args.batch}"] = replace(base, batch=args.batch)
    factors = _alternate(settings, args.repeats)
    medians = {name: float(np.median(f)) for name, f in factors.items()}
    for name, median in medians.items():
        print(f"{base.task}, {name}: median {median:.1f}x real time")
    last = medians[f"batch {args.batch}"]
    if args.batch > 1:
        print(f"{base.task}, batch {args.batch} over batch 1: {last / medians['batch 1']:.2f}")
        if args.memory:
            alone, together = (_resident_memory(base.task, b) for b in (1, args.batch))
            per_episode = (together - alone) / (args.batch - 1)
            print(
                f"{base.task}, resident memory: {alone:.0f} MB alone, {together:.0f} MB for "
                f"{args.batch} in lockstep, {per_episode:.0f} MB per further episode"
            )
    goal = "25x in lockstep and 2x batch 1" if base.task == "peg_insert" else "none set"
    print(f"goal: {goal}")
    return last


def compare_cameras(args: argparse.Namespace) -> None:
    """The same seeds without and with cameras (alone: lockstep renders none)."""
    print(f"task {args.task}, method {args.method}, operators {args.operators}")
    base = _config(args, image_size=args.image_size, batch=1)
    width, height = args.image_size
    label = f"with {' '.join(args.cameras)} at {width}x{height}"
    settings = {"without images": base, label: replace(base, cameras=tuple(args.cameras))}
    factors = _alternate(settings, args.repeats)
    without, with_images = (float(np.median(f)) for f in factors.values())
    print(f"images cost {without / with_images:.2f}x the wall time of the same collection")
    print(f"real-time factor without images: {without:.1f}")
    print(f"real-time factor with images: {with_images:.1f}")


def _resident_memory(task: str, batch: int) -> float:
    """Resident memory (MB) of a fresh process once it has run ``batch`` short episodes
    of ``task`` in lockstep, its batch's worlds still held."""
    with mp.get_context("spawn").Pool(1) as pool:
        return pool.apply(_lockstep_resident, (task, batch))


def _lockstep_resident(task: str, batch: int) -> float:
    jobs = [EpisodeArgs(task, "factr", "mixed", i, time_limit=2.0) for i in range(batch)]
    lockstep = Lockstep(batch)
    for _ in lockstep.run(jobs):
        pass
    status = Path("/proc/self/status").read_text().splitlines()
    kilobytes = next(int(line.split()[1]) for line in status if line.startswith("VmRSS:"))
    return kilobytes / 1024


def compare_backends(args: argparse.Namespace) -> None:
    """The same collection on the process pool and on a local Ray cluster, alternated."""
    from teleguide.sim.workers import connect_ray

    base = _config(args, workers=args.workers, batch=1)  # episodes alone, as measured before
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
    changes.setdefault("task", args.task)
    return CollectConfig(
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
    """Collect once into a temporary folder; print and return the real-time factor, and
    where the wall time went."""
    with tempfile.TemporaryDirectory() as tmp, timed_parts() as spent:
        start = time.perf_counter()
        summary = collect(replace(config, out=Path(tmp)), progress=False)
        wall = time.perf_counter() - start
    simulated = summary["simulated_seconds"]
    ticks = simulated / SessionConfig().servo_dt  # episode servo ticks
    parts = {**spent, "rest": wall - sum(spent.values())} if config.workers == 1 else {}
    where = ", ".join(f"{k} {v / ticks * 1e6:.0f}" for k, v in parts.items())
    print(
        f"{name}: {summary['episodes']} episodes ({summary['successes']} successes), "
        f"simulated {simulated:.0f} s, wall {wall:.0f} s on {config.workers} worker(s), "
        f"{wall / summary['episodes']:.2f} s per episode, {simulated / wall:.1f}x"
        + (f"; us per episode tick: {where}" if where else "")
    )
    return simulated / wall


if __name__ == "__main__":
    main()
