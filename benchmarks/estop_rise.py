"""How fast an e-stop's contact torque or force rises, against the frame period and the
0.2 s a warning would need.

A follower stops when a 10 ms low-pass of any joint's contact torque passes its limit, or
the net contact force on an arm passes its own (``SafetyLimits``). For each task,
``factr`` episodes with mixed operators (a skill drawn by seed) are run from ``--seed``
(``--episodes`` of them), or, with ``--dataset``, a collection's own episodes of the cause
and its first ``--episodes`` successes, from their recorded seeds and operators; a servo
hook records, at every servo tick, the worst joint's ``|tau_ext| / limit`` (the unfiltered reading;
``--cause estop_torque``) or the worst arm's net contact force over its limit
(``--cause estop_force``). For every e-stop of that cause it reports how long before the
trip that ratio last stood below 0.25, 0.5 and 0.75 of the limit (the rise), and the ratio
at the last frame 0.2 s or more before the trip: the largest over the servo ticks of that
frame's period (for the torque, what its ``observation.contact_torque_peak`` holds; the
force is not recorded). Beside it, the same ratio's 95th and 99th percentile over every
frame period of the successful episodes: an e-stop whose ratio 0.2 s ahead is below what
successes reach all the time cannot be warned of 0.2 s ahead by it.

    python benchmarks/estop_rise.py --tasks peg_insert box_open --episodes 80 --seed 90000
    python benchmarks/estop_rise.py --cause estop_force --dataset runs/cv/data/water_pour \
        --episodes 40
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
from pathlib import Path

import numpy as np

from teleguide.arms import SIDES
from teleguide.data.reader import load_dataset
from teleguide.sim.monitor import SafetyLimits
from teleguide.sim.rollout import EpisodeRun, run_episode
from teleguide.teleop.session import SessionConfig

LEVELS = (0.25, 0.5, 0.75)  # shares of the limit the rise is timed from
AHEAD_S = 0.2  # how far ahead a warning is wanted
FRAME_S = SessionConfig().policy_dt  # the frame period (25 fps)


def _episode(
    job: tuple[str, str, int, str],
) -> tuple[str, float | None, np.ndarray, np.ndarray]:
    """One ``factr`` episode (task, operators, seed, the e-stop cause timed): its cause,
    the trip time (None unless an e-stop of that cause), and the servo ticks' times and
    worst ratios to the limit."""
    task, operators, seed, cause = job
    limits = SafetyLimits()
    joint_limit = np.asarray(limits.joint_torque)
    times: list[float] = []
    ratios: list[float] = []

    def setup(run: EpisodeRun) -> None:
        def torque(t, leader, follower) -> None:
            worst = max(
                float((np.abs(follower[f"{s}_joint.tau_ext"]) / joint_limit).max()) for s in SIDES
            )
            times.append(t)
            ratios.append(worst)

        def force(t, leader, follower) -> None:
            net = run.monitor.net_contact_force(run.platform.data)
            times.append(t)
            ratios.append(float(np.linalg.norm(net, axis=1).max()) / limits.contact_force)

        run.session.servo_hooks.append(torque if cause == "estop_torque" else force)

    episode = run_episode(task, "factr", operators, seed, setup=setup)
    trip = episode.outcome.time if episode.outcome.cause == cause else None
    return episode.outcome.cause, trip, np.array(times), np.array(ratios)


def _window_peak(times: np.ndarray, ratios: np.ndarray, end: float) -> float:
    """The largest ratio over the frame period that ends at ``end``."""
    inside = (times > end - FRAME_S + 1e-9) & (times <= end + 1e-9)
    return float(ratios[inside].max()) if inside.any() else float("nan")


def _jobs(task: str, cause: str, episodes: int, seed: int, dataset: Path | None) -> list:
    """The episodes to run: ``episodes`` from ``seed``, or the dataset's of ``cause`` and
    its first ``episodes`` successes."""
    if dataset is None:
        return [(task, "mixed", seed + i, cause) for i in range(episodes)]
    recorded = load_dataset(dataset).episodes
    if {str(e["task"]) for e in recorded} != {task}:
        raise SystemExit(f"{dataset}: not a collection of {task} alone")
    if {str(e["method"]) for e in recorded} != {"factr"}:
        raise SystemExit(f"{dataset}: not a collection of factr episodes")
    stops = [e for e in recorded if e["cause"] == cause]
    successes = [e for e in recorded if e["outcome"] == "success"][:episodes]
    return [(task, str(e["operators"]), int(e["seed"]), cause) for e in stops + successes]


def measure(
    task: str, episodes: int, seed: int, workers: int, cause: str, dataset: Path | None
) -> dict:
    """Every e-stop's rise and ratio ahead, and the successes' frame-period peaks."""
    jobs = _jobs(task, cause, episodes, seed, dataset)
    with mp.get_context("spawn").Pool(workers) as pool:
        results = pool.map(_episode, jobs)
    rises = {level: [] for level in LEVELS}
    ahead: list[float] = []
    success_peaks: list[np.ndarray] = []
    causes: dict[str, int] = {}
    for ended, trip, times, ratios in results:
        causes[ended] = causes.get(ended, 0) + 1
        if ended == "success":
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
    parser.add_argument("--cause", choices=("estop_torque", "estop_force"), default="estop_torque")
    parser.add_argument("--dataset", type=Path, help="re-run this collection's episodes")
    args = parser.parse_args()
    if args.dataset is not None:
        args.tasks = [str(load_dataset(args.dataset).episodes[0]["task"])]
    what = "torque" if args.cause == "estop_torque" else "force"
    print(
        f"| task | {what} e-stops / episodes | rise from 0.25 / 0.5 / 0.75 of the limit, median "
        f"[quartiles] (ms) | ratio {AHEAD_S} s ahead, median [quartiles] | successes' frame "
        "peaks, 95th / 99th percentile | e-stops above the successes' 95th, 0.2 s ahead |"
    )
    print("|---|---|---|---|---|---|")
    for task in args.tasks:
        m = measure(task, args.episodes, args.seed, args.workers, args.cause, args.dataset)
        n = len(m["ahead"])
        if n == 0:
            print(f"| {task} | 0 / {sum(m['causes'].values())} | - | - | - | - |")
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
            f"| {task} | {n} / {sum(m['causes'].values())} | {rise} | {ahead} "
            f"| {p95:.2f} / {p99:.2f} | {above} of {n} |"
        )
        print(f"<!-- {task} causes: {m['causes']} -->")


if __name__ == "__main__":
    main()
