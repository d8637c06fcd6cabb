"""Collect teleoperation episodes with simulated operators, in parallel processes,
into a LeRobot v3 dataset.

Episode ``i`` of a collection with seed ``S`` uses seed ``S + i``, so the result does
not depend on how many workers ran it. Episodes are written in that order as they
finish; running the same collection again on the same folder resumes it, skipping the
episodes already there. Each episode records the fingerprint of the code and model that
made it, and a folder whose episodes came from other ones is refused rather than resumed.

With ``cameras`` the chosen cameras are rendered offscreen at every policy frame and
written as video features (:mod:`teleguide.sim.cameras`, :mod:`teleguide.data.video`);
the cost per frame of rendering is measured and printed before the first episode, that
of encoding after it. Without, nothing is rendered and the dataset is as before.

With ``record`` each episode this run writes is also logged, as written, to a rerun
recording (:mod:`teleguide.data.recording`), cameras included.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator, Mapping
from contextlib import AbstractContextManager, contextmanager, nullcontext
from dataclasses import dataclass, replace
from pathlib import Path

import mujoco
import numpy as np
from tqdm import tqdm

from teleguide.data.labels import outcome_counts
from teleguide.data.recording import EpisodeOutcome, Recording, camera_frames
from teleguide.data.schema import PRECURSORS, features, image_key
from teleguide.data.video import video_feature
from teleguide.data.writer import DatasetWriter, resumable_features
from teleguide.errors import ConfigError, DatasetError, check_name
from teleguide.sim.cameras import CameraConfig, gl_backend, time_rendering
from teleguide.sim.episode import Episode, episode_frames, episode_record
from teleguide.sim.intervention import InterventionConfig
from teleguide.sim.lockstep import (
    LockstepError,
    episodes_together,
    lockstep_episodes,
    split_batches,
)
from teleguide.sim.operator import SKILLS
from teleguide.sim.provenance import code_fingerprint, model_fingerprint
from teleguide.sim.rollout import EpisodeArgs
from teleguide.sim.scene import SceneConfig, build_follower_scene
from teleguide.sim.tasks import TASKS, get_task
from teleguide.sim.tasks.base import Task
from teleguide.sim.workers import Backend, check_backend, results
from teleguide.strict_json import dumps
from teleguide.teleop.methods import ExplorationConfig
from teleguide.teleop.registry import METHODS, get_method
from teleguide.teleop.session import SessionConfig

POPULATIONS = (*SKILLS, "mixed")  # one skill, or a population drawn by seed


@dataclass(frozen=True)
class CollectConfig:
    """What to collect and where."""

    task: str  # a task of the registry (``teleguide tasks``)
    method: str = "factr"  # a method (``teleguide methods``); assisted ones need ``model``
    episodes: int = 10
    operators: str = "mixed"  # a skill (expert, intermediate, novice) or "mixed"
    seed: int = 0  # episode i uses seed + i, whatever the number of workers
    out: Path = Path("runs/collect")  # the dataset folder; an existing one is resumed
    workers: int = 1  # processes (episodes at once, on Ray)
    # Where the episodes run: "pool", processes on this machine; "ray", a Ray cluster
    # (the ray extra; teleguide.sim.workers), joined at ray_address ("auto": the one this
    # machine belongs to, else a local one of `workers` CPUs). The dataset is the same.
    backend: Backend = "pool"
    ray_address: str = "auto"  # with ray: "auto", "local" or a cluster's HOST:PORT
    model: Path | None = None  # checkpoint for the assisted methods (ours, ablations)
    # Nm, exploration torque on the leaders (ExplorationConfig); 0 collects without.
    explore_std: float = 0.0
    explore_hz: float = 1.0  # its low-pass cut-off
    # 1/s, every operator's yield to a felt cue (OperatorParams.cue_yield): a population
    # for sensitivity studies; 0, the presets' value, collects the operators as drawn.
    cue_yield: float = 0.0
    # Cameras rendered into video features (front, left, right, left_wrist, right_wrist);
    # none, the default, renders nothing.
    cameras: tuple[str, ...] = ()
    image_size: tuple[int, int] = (128, 96)  # pixels, (width, height), of every camera
    shadows: bool = False  # cast shadows in the images, at about 4x the rendering cost
    # A rerun recording (.rrd) of the episodes this run collects, each under
    # ``episode_<K>`` (the viz extra); None records nothing.
    record: Path | None = None
    # A second person who watches and takes the leaders over when a careful step goes
    # wrong (teleguide.sim.intervention; "expert"), as in HG-DAgger; the frames record
    # ``intervention``. None: the operators alone.
    intervene: str | None = None
    takeover_error: float = 0.003  # m, the offset it sees that makes it take over
    # Episodes stepped together in lockstep per worker (teleguide.sim.lockstep; the same
    # episodes, bit for bit, at less Python per episode). None: its DEFAULT_BATCH where
    # lockstep runs the method (a leader method, no cameras, no watcher), else 1.
    batch: int | None = None

    @property
    def exploration(self) -> ExplorationConfig:
        """The exploration torque this collection adds."""
        return ExplorationConfig(std=self.explore_std, cutoff_hz=self.explore_hz)

    @property
    def intervention(self) -> InterventionConfig | None:
        """Who watches the episodes and takes over (None: no one)."""
        if self.intervene is None:
            return None
        return InterventionConfig(watcher=self.intervene, takeover_error=self.takeover_error)

    @property
    def camera_config(self) -> CameraConfig:
        """The cameras this collection renders."""
        return CameraConfig(self.cameras, self.image_size, self.shadows)

    def __post_init__(self) -> None:
        check_name("task", self.task, TASKS)
        check_name("method", self.method, METHODS)
        check_name("operators", self.operators, POPULATIONS)
        check_backend(self.backend)
        if self.episodes < 1 or self.workers < 1 or self.seed < 0:
            raise ConfigError(
                f"CollectConfig needs episodes and workers >= 1 and seed >= 0; got "
                f"{self.episodes}, {self.workers}, {self.seed}"
            )
        spec = get_method(self.method)
        if spec.needs_model and self.model is None:
            raise ConfigError(f"method {self.method} needs --model (a checkpoint folder)")
        if self.explore_std > 0 and not spec.has_leader:
            raise ConfigError(f"method {self.method} has no leader arm to add exploration to")
        if self.intervene is not None and not spec.has_leader:
            raise ConfigError(f"method {self.method} has no leaders for a watcher to take over")
        # Building them checks their values.
        _ = self.exploration, self.camera_config, self.intervention
        if not (math.isfinite(self.cue_yield) and self.cue_yield >= 0):
            raise ConfigError(f"cue_yield must be finite and >= 0 (1/s); got {self.cue_yield}")
        try:
            _ = self.episodes_together
        except LockstepError as error:
            raise ConfigError(f"--batch {self.batch}: {error}") from None

    def episode(self, i: int) -> EpisodeArgs:
        """The arguments of the collection's episode ``i`` (seed ``seed + i``)."""
        return EpisodeArgs(
            task=self.task,
            method=self.method,
            skill=self.operators,
            seed=self.seed + i,
            model=self.model,
            exploration=self.exploration,
            cue_yield=self.cue_yield,
            cameras=self.camera_config,
            intervention=self.intervention,
        )

    @property
    def episodes_together(self) -> int:
        """Episodes in lockstep per worker: ``batch``, or its default."""
        return episodes_together(self.episode(0), self.batch)


def _run(args: EpisodeArgs) -> tuple[dict[str, np.ndarray], dict]:
    """One episode, alone, as the dataset's frames and its record."""
    return _written(args, args.build().run())


def _run_batch(batch: tuple[EpisodeArgs, ...]) -> list[tuple[dict[str, np.ndarray], dict]]:
    """Episodes (in a worker process): one alone, several in lockstep, all at once; in
    the order given."""
    if len(batch) == 1:
        return [_run(batch[0])]
    done = dict(lockstep_episodes(batch, len(batch)))
    return [_written(batch[i], done[i]) for i in range(len(batch))]


def _written(args: EpisodeArgs, episode: Episode) -> tuple[dict[str, np.ndarray], dict]:
    return episode_frames(episode), episode_record(episode, args.skill)


def _relocated(job: EpisodeArgs, copies: Mapping[str, str]) -> EpisodeArgs:
    """``job`` with its checkpoint read from a Ray worker's copy."""
    return replace(job, model=None if job.model is None else Path(copies[str(job.model)]))


def _relocated_batch(
    batch: tuple[EpisodeArgs, ...], copies: Mapping[str, str]
) -> tuple[EpisodeArgs, ...]:
    return tuple(_relocated(job, copies) for job in batch)


def _in_order(jobs: list[EpisodeArgs], batch: int) -> Iterator[tuple[dict[str, np.ndarray], dict]]:
    """``jobs`` in lockstep in this process, ``batch`` at a time (a finished slot takes
    the next at once), each yielded as soon as it and those before it have finished."""
    waiting: dict[int, tuple[dict[str, np.ndarray], dict]] = {}
    following = 0
    for i, episode in lockstep_episodes(jobs, batch):
        waiting[i] = _written(jobs[i], episode)
        while following in waiting:
            yield waiting.pop(following)
            following += 1


@contextmanager
def _episodes(
    config: CollectConfig, jobs: list[EpisodeArgs]
) -> Iterator[Iterator[tuple[dict[str, np.ndarray], dict]]]:
    """The jobs' frames and records, in the jobs' order: alone, or in lockstep (in this
    process, or a batch per job on the workers)."""
    batch = config.episodes_together
    if batch > 1 and config.workers == 1 and config.backend == "pool":
        yield _in_order(jobs, batch)
        return
    with results(
        _run_batch,
        split_batches(jobs, batch, config.workers),
        config.workers,
        config.backend,
        config.ray_address,
        models=[] if config.model is None else [str(config.model)],
        relocate=_relocated_batch,
    ) as done:
        yield (episode for finished in done for episode in finished)


def _video_features(task: Task, cameras: CameraConfig, fps: int, show: bool) -> dict[str, dict]:
    """The collection's video features; renders a few frames of the task's world first,
    to fail before any episode runs when there is no GL, and prints what a frame costs."""
    if not cameras.cameras:
        return {}
    model = build_follower_scene(SceneConfig(), add_objects=task.add_objects).spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    seconds = time_rendering(model, data, cameras)
    if show:
        print(
            f"rendering {len(cameras.cameras)} cameras at {cameras.width}x{cameras.height} "
            f"({gl_backend()}): {seconds * 1e3:.1f} ms per frame"
        )
    feature = video_feature(cameras.height, cameras.width, fps)
    return {image_key(c): feature for c in cameras.cameras}


def summarize(summaries: list[dict]) -> dict:
    """Counts of outcomes, causes and outcomes by skill."""
    counts = outcome_counts(
        [(s["outcome"] == "success", s["cause"], s["skill"]) for s in summaries]
    )
    durations = [s["duration_s"] for s in summaries]
    out = {
        "episodes": len(summaries),
        **counts,
        "simulated_seconds": float(np.sum(durations)) if durations else 0.0,
    }
    watched = [int(s["takeovers"]) for s in summaries if s.get("takeovers") is not None]
    if watched:  # a collection with a watcher: how often it took over
        out["takeovers"] = {
            "total": sum(watched),
            "episodes_with_any": sum(n > 0 for n in watched),
        }
    return out


def _check_made_by(out: Path, episodes: list[dict], made_by: dict[str, object]) -> None:
    """Refuse to add to episodes made by other simulation code, another model or another
    exploration setting."""
    for key, now in made_by.items():
        before = {str(e.get(key, "unrecorded")) for e in episodes}
        if before - {str(now)}:
            raise DatasetError(
                f"{out}: its episodes were made with {key} {sorted(before)}, this run has "
                f"{now!r}; collect into a new folder (nothing here was changed)"
            )


def _record(
    recorder: Recording,
    frames: dict[str, np.ndarray],
    record: dict,
    dataset_features: dict[str, dict],
    row: dict,
) -> None:
    """Log one episode, as written, under the dataset's own episode index."""
    failure = int(record["failure_frame"])
    outcome = EpisodeOutcome(
        record["outcome"] == "success", str(record["cause"]), None if failure < 0 else failure
    )
    recorder.log_episode(
        f"episode_{int(row['episode_index'])}",
        frames,
        dataset_features,
        outcome,
        camera_frames(frames),
    )


def collect(config: CollectConfig, progress: bool = True) -> dict:
    """Run the episodes into the dataset at ``config.out``, each written as soon as it
    and those before it have finished, then ``summary.json`` of the whole dataset."""
    out = Path(config.out)
    task = get_task(config.task)
    fps = round(1.0 / SessionConfig().policy_dt)
    assisted = get_method(config.method).needs_model
    # Provenance first: a missing checkpoint is refused before the folder is made.
    made_by: dict[str, object] = {
        "code": code_fingerprint(),
        "model": model_fingerprint(config.model),
        "cue_yield": config.cue_yield,  # the operators' population, beyond their skill
    }
    cameras = config.camera_config
    if cameras.cameras:  # recorded only with cameras: a dataset without keeps its columns
        made_by["shadows"] = cameras.shadows
    intervention = config.intervention
    if intervention is not None:  # likewise: only a collection with a watcher records it
        made_by["intervene"] = intervention.watcher
        made_by["takeover_error"] = intervention.takeover_error
    videos = _video_features(task, cameras, fps, progress)
    dataset_features = features(
        task.feature_names(),
        assisted=assisted,
        videos=videos,
        intervention=intervention is not None,
        precursors=True,
    )
    # A collection begun before the servo-rate precursors were recorded goes on without.
    dataset_features = resumable_features(out, dataset_features, PRECURSORS)
    unrecorded = set(PRECURSORS) - set(dataset_features)
    writer = DatasetWriter(out, fps, dataset_features)
    # Episodes record their exploration themselves; a folder keeps one setting.
    _check_made_by(out, writer.episodes, {**made_by, **config.exploration.record()})
    done = {(e["task"], e["method"], e["operators"], e["seed"]) for e in writer.episodes}
    jobs = [
        config.episode(i)
        for i in range(config.episodes)
        if (config.task, config.method, config.operators, config.seed + i) not in done
    ]
    bar = tqdm(
        total=config.episodes,
        initial=config.episodes - len(jobs),
        desc=f"{config.task}/{config.method}",
        disable=not progress,
    )
    recording: AbstractContextManager[Recording | None] = (
        nullcontext() if config.record is None else Recording(config.record, f"collect-{out.name}")
    )
    finished = _episodes(config, jobs)  # in order: the dataset's episodes follow the seeds
    try:
        with finished as episodes, recording as recorder:
            for frames, record in episodes:
                start = time.perf_counter()
                frames = {k: v for k, v in frames.items() if k not in unrecorded}
                writer.add_episode(frames, task.description, {**record, **made_by})
                if videos and progress and bar.n == bar.initial:
                    frame_count = len(frames["timestamp"]) * len(videos)
                    codec = next(iter(videos.values()))["info"]["video.codec"]
                    bar.write(
                        f"writing {len(videos)} videos ({codec}): "
                        f"{(time.perf_counter() - start) / frame_count * 1e3:.1f} ms per frame"
                    )
                if recorder is not None:
                    _record(recorder, frames, record, dataset_features, writer.episodes[-1])
                bar.update()
                bar.set_postfix(success=sum(e["outcome"] == "success" for e in writer.episodes))
    finally:
        bar.close()
    summary = summarize(writer.episodes)
    summary.update(
        task=config.task, method=config.method, operators=config.operators, seed=config.seed
    )
    (out / "summary.json").write_text(dumps(summary, indent=2) + "\n")
    return summary
