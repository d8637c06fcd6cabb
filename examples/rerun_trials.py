"""Does this checkout give a recorded trial's outcome again? (how chaotic a trial is)

Re-runs the first ``--per-task`` trials of each task in a ``trials.jsonl`` (an evaluation's
or a sweep point's) with ``--method`` and ``--guidance`` under the current code, and prints
each trial's recorded and new cause and end time. Run with the guidance the file was made
with and code that differs from it only in floating-point rounding, it measures how far
rounding alone moves an episode: a floor under any paired difference.

    python examples/rerun_trials.py \
        --trials runs/val/vg_goal_const_least_lateral/points/<point>/trials.jsonl \
        --models runs/models --guidance.risk q --guidance.fixed-g 1
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from multiprocessing import Pool
from pathlib import Path

import tyro

from teleguide.assist.guidance import GuidanceConfig
from teleguide.sim.rollout import run_episode


@dataclass(frozen=True)
class Args:
    """Which trials, which method and guidance."""

    trials: Path  # a trials.jsonl
    models: Path  # a folder of checkpoints, one per task
    method: str = "ours"
    guidance: GuidanceConfig = GuidanceConfig()
    per_task: int = 5  # the first trials of each task
    workers: int = 2  # processes


def rerun(job: tuple[Args, dict]) -> tuple[dict, str, float]:
    """One recorded trial run again: the record, the new cause and end time (s)."""
    args, record = job
    model = args.models / record["task"] if args.method != "factr" else None
    episode = run_episode(
        record["task"],
        args.method,
        record["skill"],
        record["seed"],
        model=model,
        guidance=args.guidance,
        cue_yield=record.get("cue_yield", 0.0),
        time_limit=record["time_limit"],
    )
    return record, episode.outcome.cause, round(float(episode.outcome.time), 2)


def main(args: Args) -> None:
    records = [json.loads(line) for line in args.trials.read_text().splitlines() if line]
    jobs = []
    for task in dict.fromkeys(r["task"] for r in records):
        jobs += [(args, r) for r in records if r["task"] == task][: args.per_task]
    with Pool(args.workers) as pool:
        rows = pool.map(rerun, jobs, chunksize=1)
    print("| task | seed | recorded | now | same |")
    print("|---|---|---|---|---|")
    same_outcome = same_time = 0
    for record, cause, time in rows:
        before = (record["cause"], round(record["time_s"], 2))
        same_outcome += cause == record["cause"]
        same_time += (cause, time) == before
        print(
            f"| {record['task']} | {record['seed']} | {before[0]} {before[1]:.2f} s | "
            f"{cause} {time:.2f} s | {'yes' if (cause, time) == before else 'no'} |"
        )
    print(
        f"\n{same_outcome} of {len(rows)} outcomes and {same_time} of {len(rows)} end times "
        "the same"
    )


if __name__ == "__main__":
    main(tyro.cli(Args))
