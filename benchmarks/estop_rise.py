"""How fast an e-stop's contact torque rises, against the frame period and the 0.2 s a
warning would need.

A follower stops when a 10 ms low-pass of any joint's contact torque passes its limit
(``SafetyLimits``). For each task, ``factr`` episodes with mixed operators (a skill drawn
by seed) are run from ``--seed`` (``--episodes`` of them); a servo hook records, at every
servo tick, the worst joint's ``|tau_ext| / limit`` (the unfiltered reading). For every
torque e-stop (``estop_torque``) it reports how long before the trip that ratio last stood
below 0.25, 0.5 and 0.75 of the limit (the rise), and the ratio at the last frame 0.2 s
or more before the trip: the largest over the servo ticks of that frame's period (what its
``observation.contact_torque_peak`` holds). Beside it, the same ratio's 95th and 99th
percentile over every frame period of the successful episodes: an e-stop whose ratio 0.2 s
ahead is below what successes reach all the time cannot be warned of 0.2 s ahead by the
torque.

    python benchmarks/estop_rise.py --tasks peg_insert box_open --episodes 80 --seed 90000
"""

from __future__ import annotations

import argparse
import multiprocessing as mp

import numpy as np

from teleguide.arms import SIDES
from teleguide.sim.monitor import SafetyLimits
from teleguide.sim.rollout import EpisodeRun, run_episode
from teleguide.teleop.session import SessionConfig

LEVELS = (0.25, 0.5, 0.75)  # shares of the limit the rise is timed from
AHEAD_S = 0.2  # how far ahead a warning is wanted
FRAME_S = SessionConfig().policy_dt  # the frame period (25 fps)


def _episode(job: tuple[str, int]) -> tuple[str, float | None, np.ndarray, np.ndarray]:
    """One episode: its cause, the trip time (None unless a torque e-stop), and the
    servo ticks' times and worst-joint torque ratios."""
    task, seed = job
    limit = np.asarray(SafetyLimits().joint_torque)
    times: list[float] = []
    ratios: list[float] = []

    def setup(run: EpisodeRun) -> None:
        def hook(t, leader, follower) -> None:
            worst = max(
                float((np.abs(follower[f"{s}_joint.tau_ext"]) / limit).max()) for s in SIDES
            )
            times.append(t)
            ratios.append(worst)

        run.session.servo_hooks.append(hook)

    episode = run_episode(task, "factr", "mixed", seed, setup=setup)
    trip = episode.outcome.time if episode.outcome.cause == "estop_torque" else None
    return episode.outcome.cause, trip, np.array(times), np.array(ratios)


def _window_peak(times: np.ndarray, ratios: np.ndarray, end: float) -> float:
    """The largest ratio over the frame period that ends at ``end``."""
    inside = (times > end - FRAME_S + 1e-9) & (times <= end + 1e-9)
    return float(ratios[inside].max()) if inside.any() else float("nan")


def measure(task: str, episodes: int, seed: int, workers: int) -> dict:
    """Every e-stop's rise and ratio ahead, and the successes' frame-period peaks."""
    jobs = [(task, seed + i) for i in range(episodes)]
    with mp.get_context("spawn").Pool(workers) as pool:
        results = pool.map(_episode, jobs)
    rises = {level: [] for level in LEVELS}
    ahead: list[float] = []
    success_peaks: list[np.ndarray] = []
    causes: dict[str, int] = {}
    for cause, trip, times, ratios in results:
        causes[cause] = causes.get(cause, 0) + 1
        if cause == "success":
            edges = np.arange(FRAME_S, times[-1], FRAME_S)
            success_peaks.append(np.array([_window_peak(times, ratios, e) for e in edges]))
        if trip is None:
            continue
        before = times <= trip + 1e-9
        for level in LEVELS:
            below = np.flatnonzero(ratios[before] < level)
            rises[level].append(trip - times[below[-1]] if below.size else trip)
        # The last frame at or before AHEAD_S ahead of the trip (frames on the period grid).
        frame = np.floor((trip - AHEAD_S) / FRAME_S + 1e-9) * FRAME_S
        ahead.append(_window_peak(times, ratios, frame))
    peaks = np.concatenate(success_peaks) if success_peaks else np.zeros(0)
    return {"causes": causes, "rises": rises, "ahead": np.array(ahead), "success_peaks": peaks}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--tasks", nargs="+", default=["peg_insert", "box_open"])
    parser.add_argument("--episodes", type=int, default=80)
    parser.add_argument("--seed", type=int, default=90000)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    print(
        "| task | torque e-stops / episodes | rise from 0.25 / 0.5 / 0.75 of the limit, median "
        f"[quartiles] (ms) | ratio {AHEAD_S} s ahead, median [quartiles] | successes' frame "
        "peaks, 95th / 99th percentile | e-stops above the successes' 95th, 0.2 s ahead |"
    )
    print("|---|---|---|---|---|---|")
    for task in args.tasks:
        m = measure(task, args.episodes, args.seed, args.workers)
        n = len(m["ahead"])
        if n == 0:
            print(f"| {task} | 0 / {args.episodes} | - | - | - | - |")
            continue
        rise = " / ".join(
            "{:.0f} [{:.0f}, {:.0f}]".format(
                *np.percentile(np.array(m["rises"][lv]) * 1e3, [50, 25, 75])
            )
            for lv in LEVELS
        )
        ahead = "{:.2f} [{:.2f}, {:.2f}]".format(*np.nanpercentile(m["ahead"], [50, 25, 75]))
        p95, p99 = np.nanpercentile(m["success_peaks"], [95, 99])
        above = int(np.sum(m["ahead"] > p95))
        print(
            f"| {task} | {n} / {args.episodes} | {rise} | {ahead} | {p95:.2f} / {p99:.2f} "
            f"| {above} of {n} |"
        )
        print(f"<!-- {task} causes: {m['causes']} -->")


if __name__ == "__main__":
    main()
