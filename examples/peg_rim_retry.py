"""Constructed rim landings: an expert under ``factr`` whose right hand misjudges the hole
by a given offset, so that the peg lands on the rim or the chamfer; what the retries make
of it, and how far the socket tilts in the left fingers meanwhile.

Each offset replaces the right hand's per-episode misjudgement (m, world x y z) in one
episode of seed 10000; the fresh looks after a miss are drawn as usual. Prints one row
per offset: the cause, the end time, the attempts, the socket's largest tilt, and its
tilt when the second attempt begins.

    .venv/bin/python examples/peg_rim_retry.py
    .venv/bin/python examples/peg_rim_retry.py --offsets 0.009,0,0 0,0.007,0
"""

from __future__ import annotations

import argparse
import multiprocessing as mp

import numpy as np

OFFSETS = (
    "0.009,0,0",
    "-0.009,0,0",
    "0.0085,0,0",
    "0.0095,0,0",
    "0,0.006,0",
    "0,-0.0065,0",
    "0,-0.007,0",
    "-0.006,-0.006,0",
    "0.006,-0.006,0",
)


def land(offset: tuple[float, float, float]) -> tuple[str, float, int, float, float]:
    """One episode with the right hand's misjudgement set to ``offset``."""
    from teleguide.sim.rollout import EpisodeRun, run_episode
    from teleguide.sim.tasks.base import tilt

    worst, backing, again = [0.0], [False], [float("nan")]

    def setup(run: EpisodeRun) -> None:
        right = run.hands.arms[1]
        right.bias = np.array(offset, dtype=float)
        data, socket = run.platform.data, run.platform.model.body("socket").id

        def watch(t, leader, follower) -> None:
            now = tilt(data, socket)
            worst[0] = max(worst[0], now)
            detour = getattr(right, "_detour", None) is not None  # backing off after a miss
            if backing[0] and not detour and np.isnan(again[0]):
                again[0] = now  # the socket as the second attempt begins
            backing[0] = backing[0] or detour

        run.session.servo_hooks.append(watch)

    episode = run_episode("peg_insert", "factr", "expert", 10_000, setup=setup)
    return episode.outcome.cause, episode.outcome.time, episode.attempts, worst[0], again[0]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--offsets", nargs="+", default=list(OFFSETS), help="x,y,z in m")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    offsets = [tuple(float(v) for v in text.split(",")) for text in args.offsets]
    if any(len(o) != 3 for o in offsets):
        parser.error("each offset is x,y,z in metres")
    if args.workers == 1:
        rows = [land(o) for o in offsets]
    else:
        with mp.get_context("spawn").Pool(args.workers) as pool:
            rows = pool.map(land, offsets)
    print(
        "| offset (mm) | cause | time (s) | attempts | largest socket tilt (rad) "
        "| tilt at the second attempt (rad) |"
    )
    print("|---|---|---|---|---|---|")
    for offset, (cause, time, attempts, worst, again) in zip(offsets, rows, strict=True):
        mm = ", ".join(f"{1000 * v:g}" for v in offset)
        second = "-" if np.isnan(again) else f"{again:.2f}"
        print(f"| {mm} | {cause} | {time:.2f} | {attempts} | {worst:.2f} | {second} |")


if __name__ == "__main__":
    main()
