"""Side-by-side outcomes of methods on the same operators and initial states.

Trial ``i`` of every (task, method, skill) uses seed ``seed + i``, so each method meets
the same simulated operator and the same initial state in a trial.
"""

from __future__ import annotations

import multiprocessing as mp
from collections import Counter
from dataclasses import dataclass

from tqdm import tqdm

from teleguide.sim.rollout import run_episode


@dataclass(frozen=True)
class Trial:
    """One finished trial."""

    task: str
    method: str
    skill: str
    seed: int
    cause: str
    time: float
    attempts: int = 1  # 1 + the recoverable misses the operator retried

    @property
    def success(self) -> bool:
        """Whether the trial succeeded."""
        return self.cause == "success"


def _run(job: tuple[str, str, str, int, float | None]) -> Trial:
    task, method, skill, seed, time_limit = job
    episode = run_episode(task, method, skill, seed, time_limit=time_limit)
    outcome = episode.outcome
    return Trial(
        task=task,
        method=method,
        skill=skill,
        seed=seed,
        cause=outcome.cause,
        time=outcome.time,
        attempts=episode.attempts,
    )


def compare(
    tasks: list[str],
    methods: list[str],
    skills: list[str],
    trials: int,
    seed: int = 10_000,
    workers: int = 2,
    progress: bool = True,
    time_limit: float | None = None,
) -> list[Trial]:
    """Run every task x method x skill x trial; returns the trials in job order
    (assisted methods are evaluated with their models by :mod:`teleguide.eval`).
    ``time_limit`` (s) replaces the task's 30 s, as an evaluation protocol does."""
    jobs = [
        (t, m, s, seed + i, time_limit)
        for t in tasks
        for m in methods
        for s in skills
        for i in range(trials)
    ]
    if workers == 1:
        return [_run(j) for j in tqdm(jobs, disable=not progress)]
    with mp.get_context("spawn").Pool(workers) as pool:
        return list(tqdm(pool.imap(_run, jobs), total=len(jobs), disable=not progress))


def outcome_table(results: list[Trial]) -> str:
    """Markdown: success, failure rate, completion time and causes per group."""
    lines = [
        "| task | method | skill | success | failure rate | mean time (s) | e-stops | causes |",
        "|---|---|---|---|---|---|---|---|",
    ]
    groups = dict.fromkeys((r.task, r.method, r.skill) for r in results)
    for key in groups:
        rows = [r for r in results if (r.task, r.method, r.skill) == key]
        ok = [r.time for r in rows if r.success]
        causes = Counter(r.cause for r in rows if not r.success)
        stops = sum(n for c, n in causes.items() if c.startswith("estop"))
        mean = f"{sum(ok) / len(ok):.1f}" if ok else "-"
        lines.append(
            f"| {key[0]} | {key[1]} | {key[2]} | {len(ok)}/{len(rows)} | "
            f"{1 - len(ok) / len(rows):.0%} | {mean} | {stops} | {dict(sorted(causes.items()))} |"
        )
    return "\n".join(lines)


def estops_by_method(results: list[Trial]) -> dict[str, int]:
    """Emergency stops per method, over everything it ran."""
    counts: Counter[str] = Counter()
    for r in results:
        counts[r.method] += r.cause.startswith("estop")
    return dict(counts)
