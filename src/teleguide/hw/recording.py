"""Labelled episodes on the real station, recorded into a LeRobot v3 dataset.

Each episode is one :func:`~teleguide.hw.station.run_station` session (connect,
alignment guard, ramp, ordered shutdown) of up to ``duration`` seconds. Its policy-rate
frames become the columns the simulation writes (:mod:`teleguide.data.columns`), less
``observation.environment_state``: a real station knows no object poses. After the
session the operator's key labels it (:mod:`teleguide.hw.labels`): success, failure,
discard (not written) or quit (not written, and no more episodes). During it, the "now"
key marks the failure frame (a failure without one fails at its last frame), an outcome
key ends it at once with that outcome, and the quit key ends it, still to be labelled,
and the collection after it. With ``interventions``, the intervene key, pressed by an
expert standing by as it takes the handles and again as it lets go (a second pedal),
toggles who acts, recorded per frame as ``intervention`` (``collect --intervene`` in
simulation; docs/hardware.md).

Each labelled episode is written as soon as it is labelled, by the crash-safe writer: a
kill, a fault or Ctrl-C loses at most the episode in progress, and running again on the
same folder appends to it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from teleguide.data import lerobot as fmt
from teleguide.data.columns import frame_columns, stack_frames
from teleguide.data.labels import outcome_counts
from teleguide.data.schema import INTERVENTION, PRECURSORS, features
from teleguide.data.writer import DatasetWriter, resumable_features
from teleguide.errors import ConfigError
from teleguide.hw.labels import LabelKeys, LabelSource, ask_label
from teleguide.hw.rate import RateReport
from teleguide.hw.station import StationConfig, run_station
from teleguide.robot.coupling import JointCoupling
from teleguide.teleop.gravity import GravityCompensation
from teleguide.teleop.interfaces import Robot, Teleoperator
from teleguide.teleop.session import Frame, records_precursors

CAUSE = "operator"  # a failure's cause: the operator's call, not a detector's


@dataclass(frozen=True)
class RecordingConfig:
    """How many episodes, how long each, who operates and where they are written."""

    out: Path  # the dataset folder; an existing dataset of the station is appended to
    episodes: int = 10  # sessions to run, discarded ones included
    duration: float = 60.0  # s, the longest episode; an outcome key ends one sooner
    operator: str = "operator"  # the operator's name, recorded with each episode
    skill: str = "unknown"  # their skill (expert, intermediate, novice), for the splits
    task: str = "bimanual teleoperation"  # the dataset's task (LeRobot's task text)
    keys: LabelKeys = LabelKeys()
    # Record who acts (the intervene key toggles it) as the frames' ``intervention``.
    interventions: bool = False

    def __post_init__(self) -> None:
        if self.episodes < 1 or not (math.isfinite(self.duration) and self.duration > 0):
            raise ConfigError(
                f"RecordingConfig needs episodes >= 1 and a finite duration > 0 s; got "
                f"{self.episodes}, {self.duration}"
            )
        if not (self.operator.strip() and self.skill.strip() and self.task.strip()):
            raise ConfigError("RecordingConfig needs a non-empty operator, skill and task")


class _Keys:
    """The policy hook that keeps the frames and polls the operator's keys: the "now"
    key marks the failure frame (the first press counts: a failure is irreversible), an
    outcome key or the quit key ends the episode."""

    def __init__(self, source: LabelSource, keys: LabelKeys) -> None:
        self.source, self.keys = source, keys
        self.frames: list[Frame] = []
        self.failure_frame: int | None = None
        self.pressed: str | None = None  # the outcome (or quit) pressed during the episode
        self.intervening = False  # whether the second person holds the leaders
        self.taken: list[bool] = []  # per frame, whether it did
        self.takeovers = 0

    def __call__(self, frame: Frame) -> bool:
        self.frames.append(frame)
        key = self.source.poll()
        if key is not None and self.keys.is_intervene(key):
            self.intervening = not self.intervening
            self.takeovers += self.intervening
        self.taken.append(self.intervening)  # a press counts from its own frame on
        if key is None or self.keys.is_intervene(key):
            return False
        if self.keys.is_now(key):
            if self.failure_frame is None:
                self.failure_frame = len(self.frames) - 1
            return False
        self.pressed = self.keys.outcome(key)
        return self.pressed is not None


def station_record(
    success: bool,
    failure_frame: int | None,
    length: int,
    policy_dt: float,
    method: str,
    config: RecordingConfig,
    report: RateReport,
) -> dict:
    """The per-episode metadata of a station episode, as the simulation's
    (``teleguide.sim.episode.episode_record``) where they share a meaning: no seed
    (-1), the operator's name and skill, the loop's overruns."""
    frame = None if success else (length - 1 if failure_frame is None else failure_frame)
    if success:
        detail = "labelled success by the operator"
    elif failure_frame is None:
        detail = "labelled failure by the operator; no frame marked, the last one taken"
    else:
        detail = f"labelled failure by the operator; marked at frame {failure_frame}"
    return {
        "outcome": "success" if success else "failure",
        "cause": "success" if success else CAUSE,
        "failure_frame": -1 if frame is None else int(frame),
        "event_time_s": float("nan") if frame is None else frame * policy_dt,
        "duration_s": length * policy_dt,
        "task": config.task,
        "method": method,
        "skill": config.skill,
        "operators": config.skill,
        "operator": config.operator,
        "seed": -1,  # a person, not a seeded simulation
        "attempts": 1,
        "detail": detail,
        "overruns": int(report.overruns),
        "worst_lateness_s": float(report.worst_lateness),
    }


def record_episodes(
    config: RecordingConfig,
    station: StationConfig,
    robot: Robot,
    teleop: Teleoperator,
    couplings: Mapping[str, JointCoupling],
    gravity: GravityCompensation,
    labels: LabelSource,
    say: Callable[[str], None] = print,
) -> dict:
    """Run up to ``config.episodes`` labelled sessions into the dataset at
    ``config.out`` (see the module) and write its ``summary.json``; returns the summary.
    ``say`` tells the operator what to do, one line at a time."""
    session = station.session
    if config.duration < session.policy_dt:
        raise ConfigError(
            f"RecordingConfig.duration must be at least one frame ({session.policy_dt} s)"
        )
    keys = config.keys
    wanted = features(None, intervention=config.interventions, precursors=records_precursors(robot))
    # A station dataset begun before the servo-rate precursors goes on without them.
    kept = resumable_features(Path(config.out), wanted, PRECURSORS)
    writer = DatasetWriter(Path(config.out), round(1 / session.policy_dt), kept)
    discarded = sessions = 0
    for number in range(1, config.episodes + 1):
        say(
            f"episode {number}/{config.episodes}: up to {config.duration:g} s; {keys.now} "
            f"marks a failure, {keys.success}/{keys.failure}/{keys.discard} end it, "
            f"{keys.quit} ends it and the collection"
        )
        hook = _Keys(labels, keys)
        labels.start_episode()
        report = run_station(station, robot, teleop, couplings, gravity, config.duration, [hook])
        sessions += 1
        say(f"{len(hook.frames)} frames; {report.line(session.servo_dt)}")
        quitting = hook.pressed == "quit"
        label = hook.pressed
        if label is None or quitting:
            say(f"label episode {number}: {keys.choices}")
            label = ask_label(labels, keys, say)
        if label in ("discard", "quit"):
            discarded += 1
            say(f"episode {number} discarded")
        else:
            success = label == "success"
            streams = stack_frames(hook.frames)
            if config.interventions:
                streams[INTERVENTION] = np.array(hook.taken, dtype=bool)
            columns = frame_columns(streams, success)
            record = station_record(
                success,
                hook.failure_frame,
                len(hook.frames),
                session.policy_dt,
                station.method,
                config,
                report,
            )
            if config.interventions:
                record["takeovers"] = hook.takeovers
            columns = {k: v for k, v in columns.items() if k in kept or k not in PRECURSORS}
            index = writer.add_episode(columns, config.task, record)
            _write_summary(writer, sessions, discarded)  # kept current: a fault may follow
            say(f"episode {number} written as {index}: {label}")
        if quitting or label == "quit":
            break
    return _write_summary(writer, sessions, discarded)


def _write_summary(writer: DatasetWriter, sessions: int, discarded: int) -> dict:
    """Counts over the whole dataset (earlier runs included), and this run's sessions."""
    episodes = writer.episodes
    counts = outcome_counts(
        [(e["outcome"] == "success", str(e["cause"]), str(e["skill"])) for e in episodes]
    )
    summary = {
        "episodes": len(episodes),
        **counts,
        "seconds": float(sum(float(e["duration_s"]) for e in episodes)),
        "sessions_this_run": sessions,
        "discarded_this_run": discarded,
    }
    fmt.write_json(writer.root / "summary.json", summary)
    return summary
