"""The evaluation protocol: tasks x methods x trials with held-out operators.

Trial ``i`` of a task has the same operator (skill ``skills[i % len(skills)]``, drawn
with seed ``seed + i``) and the same initial state under every method, so methods are
compared on equal footing. Evaluation seeds start far from collection seeds (collection
uses small seeds by default), so evaluation operators are held out. Each finished trial
is appended to ``trials.jsonl``; running again resumes, skipping finished trials that
match this run in seed, skill, model, guidance setting and simulation code (others run
again).

With ``record`` each trial this run runs is also logged to a rerun recording, under
``<task>/trial_<i>/<method>``: the same trial's methods side by side, on one timeline.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Iterator, Mapping
from contextlib import AbstractContextManager, contextmanager, nullcontext
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from teleguide.assist.guidance import GuidanceConfig
from teleguide.data.recording import EpisodeOutcome, Recording
from teleguide.data.schema import ENVIRONMENT, PRECURSORS, action_slices, features
from teleguide.errors import CheckpointError, ConfigError, check_name
from teleguide.sim.episode import Episode, episode_frames
from teleguide.sim.lockstep import (
    LockstepError,
    episodes_together,
    lockstep_episodes,
    split_batches,
)
from teleguide.sim.operator import SKILLS
from teleguide.sim.provenance import code_fingerprint, model_fingerprint
from teleguide.sim.rollout import EpisodeArgs, load_model
from teleguide.sim.tasks import TASKS, get_task, paper_tasks
from teleguide.sim.workers import Backend, check_backend, results
from teleguide.strict_json import dumps
from teleguide.teleop.registry import METHODS, get_method

EVAL_SEED = 100_000  # operators and initial states disjoint from collections
FINAL_FRAMES = 25  # the trial's last second at 25 frames/s: its final approach


@dataclass(frozen=True)
class EvalConfig:
    """What to evaluate and where."""

    tasks: tuple[str, ...] = ("pen_uncap", "cup_handover")  # tasks of the registry
    methods: tuple[str, ...] = ("human", "gello", "vr", "factr", "ours")  # of the registry
    trials: int = 10  # per task and method; trial i is the same for every method
    # Checkpoints of the assisted methods: MODELS/<task>/ (and <task>_no_cql/, ...).
    models: Path | None = None
    seed: int = EVAL_SEED  # trial i's operator and initial state come from seed + i
    skills: tuple[str, ...] = ("intermediate", "novice")  # trial i: skills[i % len]
    out: Path = Path("runs/evaluate")
    workers: int = 2  # processes (trials at once, on Ray)
    # Where the trials run: "pool", processes on this machine; "ray", a Ray cluster (the
    # ray extra; teleguide.sim.workers), joined at ray_address ("auto": the one this machine
    # belongs to, else a local one of `workers` CPUs). The trials are the same.
    backend: Backend = "pool"
    ray_address: str = "auto"  # with ray: "auto", "local" or a cluster's HOST:PORT
    guidance: GuidanceConfig = GuidanceConfig()  # Algorithm 2's gains for assisted methods
    # 1/s, every operator's yield to a felt cue (OperatorParams.cue_yield): a population
    # for sensitivity studies; 0, the presets' value, leaves the operators as drawn.
    cue_yield: float = 0.0
    # s per trial. The data episodes keep the paper's 30 s; its Table I times run past
    # that (cup handover 60-98 s, box opening 144 s and more), so an evaluation cannot
    # share the data's limit without cutting off the retries it means to measure. The
    # scripted operators here finish in 8-40 s: 60 s leaves room for two or three
    # attempts without letting a stuck trial run for minutes.
    time_limit: float = 60.0
    # A rerun recording (.rrd) of the trials this run runs (the viz extra); a resumed
    # run records only the trials it had left. None records nothing.
    record: Path | None = None
    # Trials stepped together in lockstep per worker, each task and method's
    # (teleguide.sim.lockstep; the same trials, bit for bit), for the methods lockstep
    # runs (the others run alone). None: lockstep's default.
    batch: int | None = None

    def __post_init__(self) -> None:
        for task in self.tasks:
            check_name("task", task, TASKS)
        for method in self.methods:
            check_name("method", method, METHODS)
        for skill in self.skills:
            check_name("skill", skill, SKILLS)
        check_backend(self.backend)
        if not (self.tasks and self.methods and self.skills):
            raise ConfigError("EvalConfig needs at least one task, method and skill")
        if not (math.isfinite(self.time_limit) and self.time_limit > 0):
            raise ConfigError(f"time_limit must be finite and > 0 (s); got {self.time_limit}")
        if not (math.isfinite(self.cue_yield) and self.cue_yield >= 0):
            raise ConfigError(f"cue_yield must be finite and >= 0 (1/s); got {self.cue_yield}")
        if self.trials < 1 or self.workers < 1 or self.seed < 0:
            raise ConfigError(
                f"EvalConfig needs trials and workers >= 1 and seed >= 0; got {self.trials}, "
                f"{self.workers}, {self.seed}"
            )
        if self.batch is not None and self.batch < 1:
            raise ConfigError(f"batch must be >= 1 trial; got {self.batch}")

    def model_for(self, task: str, method: str) -> Path | None:
        """The checkpoint an assisted method uses on a task (None for the baselines)."""
        spec = get_method(method)
        if not spec.needs_model:
            return None
        if self.models is None:
            raise ConfigError(f"method {method} needs --models (a folder of checkpoints)")
        path = Path(self.models) / f"{task}{spec.model_variant}"
        if not (path / "model.safetensors").is_file():
            raise CheckpointError(f"{path}: no model.safetensors ({method} on {task} needs it)")
        return path

    def guidance_id(self, method: str) -> str:
        """What a finished trial of ``method`` records of the guidance setting ("" for
        the methods without assistance, which it cannot change)."""
        spec = get_method(method)
        if not spec.needs_model:
            return ""
        # What the method runs (its own pins applied); the periods are the session's,
        # whatever the config says (rollout sets them).
        effective = asdict(spec.guidance_for(self.guidance))
        setting = {k: v for k, v in effective.items() if k not in ("dt_pi", "dt_s")}
        if setting["direction"] == "actor":  # as before the choice existed: those resume
            del setting["direction"]
        text = json.dumps(setting, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:12]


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
    operator_effort: float | None  # integral of |tau_hand|^2, Nm^2 s (None without a leader)
    model: str = ""  # fingerprint of the checkpoint ("" for none)
    code: str = ""  # fingerprint of the simulation code that ran it
    guidance: str = ""  # fingerprint of the guidance setting ("" without assistance)
    cue_yield: float = 0.0  # 1/s, the operators' yield to a felt cue
    attempts: int = 1  # tries at the task (1 + the recoverable misses retried)
    time_limit: float = 30.0  # s the trial was given
    # Mean intensity over the trial's last second, the final approach: the peg going in,
    # the cup set down. Guidance that helps must be on there, not only after a failure.
    mean_g_final: float = float("nan")
    # Share of the trial's frames with some leader joint's guidance torque at tau_max: how
    # often the guidance pushes as hard as it may (0 for the baselines).
    frac_tau_at_max: float = 0.0

    @property
    def key(self) -> str:
        """What a resumed run matches a finished trial by."""
        return _job_key(
            self.task,
            self.method,
            self.trial,
            self.skill,
            self.seed,
            self.model,
            self.guidance,
            self.code,
            self.cue_yield,
            self.time_limit,
        )


def _job_key(*parts: object) -> str:
    return "/".join(map(str, parts))


@dataclass(frozen=True)
class TrialJob:
    """One trial to run, as a worker process receives it."""

    task: str
    method: str
    trial: int
    skill: str
    seed: int
    model: str | None
    guidance: GuidanceConfig
    cue_yield: float = 0.0
    time_limit: float = 60.0
    record: bool = False  # also return the trial's dataset columns, for a recording


@dataclass(frozen=True)
class TrialFrames:
    """What a recording of one trial needs: its dataset columns and failure frame."""

    columns: dict[str, np.ndarray]
    failure_frame: int | None  # the first irreversible event's frame; None for a success


def share_at_bound(torque: np.ndarray, bound: float) -> float:
    """Share of frames (rows of ``torque``, Nm per joint) with some joint at ``bound``: the
    guidance torque is clipped there, so a hair under it counts as at it."""
    torque = np.asarray(torque, dtype=float)
    if not len(torque):
        return 0.0
    return float(np.mean(np.abs(torque).max(axis=1) >= bound * (1 - 1e-6)))


def run_trial(job: TrialJob) -> tuple[TrialRecord, TrialFrames | None]:
    """Run one trial (in a worker process); with ``job.record``, its frames come back
    with it."""
    return trial_result(job, trial_episode(job).build().run())


def run_trials(jobs: tuple[TrialJob, ...]) -> list[tuple[TrialRecord, TrialFrames | None]]:
    """Trials (in a worker process): one alone, several in lockstep, all at once."""
    return list(_streamed(jobs, len(jobs)))


def trial_episode(job: TrialJob) -> EpisodeArgs:
    """The episode a trial runs."""
    return EpisodeArgs(
        task=job.task,
        method=job.method,
        skill=job.skill,
        seed=job.seed,
        model=job.model,
        guidance=job.guidance,
        cue_yield=job.cue_yield,
        time_limit=job.time_limit,
    )


def trial_result(job: TrialJob, episode: Episode) -> tuple[TrialRecord, TrialFrames | None]:
    """A finished trial's record (and, with ``job.record``, its frames)."""
    f = episode.frames
    if "assist.g" in f:
        g = f["assist.g"]
        joints = np.r_[tuple(action_slices().values())]  # both arms' joint velocities
        tele = np.concatenate([f[f"action.{s}_joint.vel"] for s in action_slices()], 1)
        actor = f["assist.a_assist"][:, joints]
        mean_g, above = float(g.mean()), float(np.mean(g > 0.5))
        mean_g_final = float(g[-FINAL_FRAMES:].mean())
        departure = float(np.abs(actor - tele).mean())
        frac_tau_at_max = share_at_bound(f["assist.tau_guide"], job.guidance.tau_max)
    else:
        mean_g = above = departure = mean_g_final = frac_tau_at_max = 0.0
    record = TrialRecord(
        task=job.task,
        method=job.method,
        trial=job.trial,
        skill=job.skill,
        seed=job.seed,
        success=episode.outcome.success,
        cause=episode.outcome.cause,
        time_s=float(episode.outcome.time),
        estop=episode.outcome.cause.startswith("estop"),
        mean_g=mean_g,
        frac_g_above_0_5=above,
        mean_abs_a_minus_a_tele=departure,
        operator_effort=episode.operator_effort,
        mean_g_final=mean_g_final,
        frac_tau_at_max=frac_tau_at_max,
        cue_yield=job.cue_yield,
        attempts=episode.attempts,
        time_limit=job.time_limit,
    )
    if not job.record:
        return record, None
    failure = None if episode.outcome.success else episode.event_frame
    return record, TrialFrames(episode_frames(episode), failure)


def _finished(log: Path) -> dict[str, TrialRecord]:
    """The trials already in ``trials.jsonl``, by key."""
    done: dict[str, TrialRecord] = {}
    if log.exists():
        for line in log.read_text().splitlines():
            try:
                record = TrialRecord(**json.loads(line))
            except (json.JSONDecodeError, TypeError):
                continue  # a line cut short by a killed run: that trial runs again
            done[record.key] = record
    return done


def _models(config: EvalConfig) -> dict[tuple[str, str], Path | None]:
    """Each (task, method)'s checkpoint, each loaded once here, so that a missing or
    corrupt one is refused, naming its file, before anything runs or is written."""
    models = {(t, m): config.model_for(t, m) for t in config.tasks for m in config.methods}
    for (task, _), path in models.items():
        if path is not None:
            load_model(path, get_task(task))  # read once per process, and cached
    return models


def evaluate(config: EvalConfig, progress: bool = True) -> list[TrialRecord]:
    """Run (or finish) every trial; returns all of them, in task, method, trial order."""
    models = _models(config)
    out = Path(config.out)
    out.mkdir(parents=True, exist_ok=True)
    log = out / "trials.jsonl"
    done = _finished(log)
    code = code_fingerprint()
    wanted: list[str] = []
    jobs: list[TrialJob] = []
    made_by: dict[tuple[str, str], tuple[str, str]] = {}  # (task, method) -> (model, guidance)
    for (task, method), model in models.items():
        made_by[task, method] = (model_fingerprint(model), config.guidance_id(method))
        for i in range(config.trials):
            skill, seed = config.skills[i % len(config.skills)], config.seed + i
            key = _job_key(
                task,
                method,
                i,
                skill,
                seed,
                *made_by[task, method],
                code,
                config.cue_yield,
                config.time_limit,
            )
            wanted.append(key)
            if key not in done:
                job = TrialJob(
                    task=task,
                    method=method,
                    trial=i,
                    skill=skill,
                    seed=seed,
                    model=None if model is None else str(model),
                    guidance=config.guidance,
                    cue_yield=config.cue_yield,
                    time_limit=config.time_limit,
                    record=config.record is not None,
                )
                jobs.append(job)
    total = len(config.tasks) * len(config.methods) * config.trials
    bar = tqdm(total=total, initial=total - len(jobs), desc="evaluate", disable=not progress)
    recording: AbstractContextManager[Recording | None] = (
        nullcontext() if config.record is None else Recording(config.record, f"evaluate-{out.name}")
    )
    finished = _trial_results(config, jobs, [str(p) for p in models.values() if p is not None])
    try:
        with finished as trials, open(log, "a") as f, recording as recorder:
            for record, frames in trials:
                model_id, guidance_id = made_by[record.task, record.method]
                record = replace(record, model=model_id, guidance=guidance_id, code=code)
                f.write(dumps(asdict(record)) + "\n")
                f.flush()
                done[record.key] = record
                if recorder is not None and frames is not None:
                    _record(recorder, record, frames)
                bar.update()
    finally:
        bar.close()
    return [done[key] for key in wanted]


def _relocated(job: TrialJob, copies: Mapping[str, str]) -> TrialJob:
    """``job`` with its checkpoint read from a Ray worker's copy."""
    return job if job.model is None else replace(job, model=copies[job.model])


def _relocated_batch(jobs: tuple[TrialJob, ...], copies: Mapping[str, str]) -> tuple:
    return tuple(_relocated(job, copies) for job in jobs)


@contextmanager
def _trial_results(
    config: EvalConfig, jobs: list[TrialJob], models: list[str]
) -> Iterator[Iterator[tuple[TrialRecord, TrialFrames | None]]]:
    """The jobs' results as they finish: each task and method's trials in lockstep where
    lockstep runs the method (``config.batch`` at a time: in this process, each written
    as it finishes, or a batch per job on the workers), the others alone."""
    groups: dict[tuple[str, str], list[TrialJob]] = {}
    for job in jobs:
        groups.setdefault((job.task, job.method), []).append(job)
    batches: list[tuple[tuple[TrialJob, ...], int]] = []  # each group, and its batch
    for group in groups.values():
        try:
            batch = episodes_together(trial_episode(group[0]), config.batch)
        except LockstepError:  # a method lockstep does not run: alone
            batch = 1
        batches.append((tuple(group), batch))
    if config.workers == 1 and config.backend == "pool":
        yield (result for group, batch in batches for result in _streamed(group, batch))
        return
    units = [unit for group, b in batches for unit in split_batches(group, b, config.workers)]
    with results(
        run_trials,
        units,
        config.workers,
        config.backend,
        config.ray_address,
        ordered=False,
        models=models,
        relocate=_relocated_batch,
    ) as finished:
        yield (result for done in finished for result in done)


def _streamed(
    jobs: tuple[TrialJob, ...], batch: int
) -> Iterator[tuple[TrialRecord, TrialFrames | None]]:
    """Trials in this process, each as it finishes: alone (``batch`` 1), else in lockstep,
    ``batch`` at a time (a finished slot takes the next trial)."""
    if batch == 1:
        yield from (run_trial(job) for job in jobs)
        return
    episodes = [trial_episode(job) for job in jobs]
    for i, episode in lockstep_episodes(episodes, batch):
        yield trial_result(jobs[i], episode)


def _record(recorder: Recording, record: TrialRecord, frames: TrialFrames) -> None:
    """Log one finished trial under ``<task>/trial_<i>/<method>``."""
    columns = frames.columns
    names = get_task(record.task).feature_names() if ENVIRONMENT in columns else None
    recorder.log_episode(
        f"{record.task}/trial_{record.trial:03d}/{record.method}",
        columns,
        features(names, assisted="assist.g" in columns, precursors=set(PRECURSORS) <= set(columns)),
        EpisodeOutcome(record.success, record.cause, frames.failure_frame),
    )


PAPER_TRIALS = 40  # per task and method, as the paper's Table I


def paper_protocol(config: EvalConfig) -> EvalConfig:
    """The paper's tasks (those the registry has, in Table I's order; ``peg_insert``, not
    one of them, is left out) and its 40 trials per task and method, unless ``config``
    asks for another number of trials than the default (a quick look at all ten)."""
    default = next(f.default for f in fields(EvalConfig) if f.name == "trials")
    trials = PAPER_TRIALS if config.trials == default else config.trials
    return replace(config, tasks=paper_tasks(), trials=trials)
