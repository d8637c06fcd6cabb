"""The evaluation protocol: tasks x methods x trials with held-out operators.

Trial ``i`` of a task has the same operator (skill ``skills[i % len(skills)]``, drawn
with seed ``seed + i``) and the same initial state under every method, so methods are
compared on equal footing. Evaluation seeds start far from collection seeds (collection
uses small seeds by default), so evaluation operators are held out. Each finished trial
is appended to ``trials.jsonl``; running again resumes, skipping finished trials that
match this run in seed, skill, model and simulation code (others run again).
"""

from __future__ import annotations

import json
import multiprocessing as mp
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from teleguide.data.schema import action_slices
from teleguide.sim.provenance import code_fingerprint, model_fingerprint
from teleguide.sim.rollout import ASSIST_METHODS, METHODS, run_episode
from teleguide.sim.tasks import TASKS

EVAL_SEED = 100_000  # operators and initial states disjoint from collections


@dataclass(frozen=True)
class EvalConfig:
    """What to evaluate and where."""

    tasks: tuple[str, ...]
    methods: tuple[str, ...] = ("human", "gello", "vr", "factr", "ours")
    trials: int = 10
    models: Path | None = None  # MODELS/<task>/ (and <task>_no_cql/, <task>_no_aux/)
    seed: int = EVAL_SEED
    skills: tuple[str, ...] = ("intermediate", "novice")
    out: Path = Path("runs/evaluate")
    workers: int = 2

    def __post_init__(self) -> None:
        for task in self.tasks:
            if task not in TASKS:
                raise KeyError(f"unknown task {task!r}; expected one of {sorted(TASKS)}")
        for method in self.methods:
            if method not in METHODS:
                raise KeyError(f"unknown method {method!r}; expected one of {METHODS}")
        if self.trials < 1 or self.workers < 1 or not self.skills:
            raise ValueError("trials and workers must be >= 1, and skills non-empty")
        assisted = [m for m in self.methods if m in ASSIST_METHODS]
        if assisted and self.models is None:
            raise ValueError(f"methods {assisted} need --models (trained checkpoints)")

    def model_for(self, task: str, method: str) -> Path | None:
        """The checkpoint an assisted method uses on a task (None for the baselines)."""
        if method not in ASSIST_METHODS or self.models is None:
            return None
        variant = {"ours_no_cql": "_no_cql", "ours_no_aux": "_no_aux"}.get(method, "")
        path = Path(self.models) / f"{task}{variant}"
        if not (path / "model.safetensors").exists():
            raise FileNotFoundError(f"{method} on {task} needs a checkpoint at {path}")
        return path


@dataclass(frozen=True)
class TrialRecord:
    """One finished trial, with what the paper measures and what it does not."""

    task: str
    method: str
    trial: int
    skill: str
    seed: int
    success: bool
    cause: str
    time_s: float
    estop: bool
    mean_g: float  # mean guidance intensity (0 for the baselines)
    frac_g_above_0_5: float
    mean_abs_a_minus_a_tele: float  # actor's departure from the operator, rad/s
    operator_effort: float  # integral of |tau_hand|^2, Nm^2 s (NaN without a leader)
    model: str = ""  # fingerprint of the checkpoint ("" for none)
    code: str = ""  # fingerprint of the simulation code that ran it

    @property
    def key(self) -> str:
        """What a resumed run matches a finished trial by."""
        return _job_key(
            self.task, self.method, self.trial, self.skill, self.seed, self.model, self.code
        )


def _job_key(*parts) -> str:
    return "/".join(map(str, parts))


def run_trial(job: tuple[str, str, int, str, int, str | None]) -> TrialRecord:
    """Run one trial (in a worker process)."""
    task, method, trial, skill, seed, model = job
    episode = run_episode(task, method, skill, seed, model=model)
    f = episode.frames
    if "assist.g" in f:
        g = f["assist.g"]
        joints = np.r_[tuple(action_slices().values())]  # both arms' joint velocities
        tele = np.concatenate([f[f"action.{s}_joint.vel"] for s in action_slices()], 1)
        actor = f["assist.a_assist"][:, joints]
        mean_g, above = float(g.mean()), float(np.mean(g > 0.5))
        departure = float(np.abs(actor - tele).mean())
    else:
        mean_g = above = departure = 0.0
    return TrialRecord(
        task,
        method,
        trial,
        skill,
        seed,
        episode.outcome.success,
        episode.outcome.cause,
        float(episode.outcome.time),
        episode.outcome.cause.startswith("estop"),
        mean_g,
        above,
        departure,
        float(episode.operator_effort),
    )


def evaluate(config: EvalConfig, progress: bool = True) -> list[TrialRecord]:
    """Run (or finish) every trial; returns all of them, in task, method, trial order."""
    out = Path(config.out)
    out.mkdir(parents=True, exist_ok=True)
    log = out / "trials.jsonl"
    done: dict[str, TrialRecord] = {}
    if log.exists():
        for line in log.read_text().splitlines():
            try:
                record = TrialRecord(**json.loads(line))
            except (json.JSONDecodeError, TypeError):
                continue  # a line cut short by a killed run: that trial runs again
            done[record.key] = record
    code = code_fingerprint()
    wanted, model_ids, jobs = [], {}, []
    for task in config.tasks:
        for method in config.methods:
            model = config.model_for(task, method)
            model_ids[task, method] = model_fingerprint(model)
            for i in range(config.trials):
                skill = config.skills[i % len(config.skills)]
                model_id = model_ids[task, method]
                key = _job_key(task, method, i, skill, config.seed + i, model_id, code)
                wanted.append(key)
                if key not in done:
                    jobs.append(
                        (
                            task,
                            method,
                            i,
                            skill,
                            config.seed + i,
                            None if model is None else str(model),
                        )
                    )
    total = len(config.tasks) * len(config.methods) * config.trials
    bar = tqdm(total=total, initial=total - len(jobs), desc="evaluate", disable=not progress)
    pool = (
        None
        if config.workers == 1 or len(jobs) <= 1
        else mp.get_context("spawn").Pool(min(config.workers, len(jobs)))
    )
    results = map(run_trial, jobs) if pool is None else pool.imap_unordered(run_trial, jobs)
    try:
        with open(log, "a") as f:
            for record in results:
                record = replace(record, model=model_ids[record.task, record.method], code=code)
                f.write(json.dumps(asdict(record)) + "\n")
                f.flush()
                done[record.key] = record
                bar.update()
    finally:
        bar.close()
        if pool is not None:
            pool.terminate()
            pool.join()
    return [done[key] for key in wanted]


def paper_protocol(config: EvalConfig) -> EvalConfig:
    """Every available task, 40 trials per task and method, as in the paper."""
    return replace(config, tasks=tuple(TASKS), trials=40)
