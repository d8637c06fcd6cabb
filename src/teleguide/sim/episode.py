"""A finished episode, and how it becomes a dataset's frames and metadata.

The simulation hands episodes to the data layer in the data layer's own terms (feature
columns and JSON-ready metadata), so that ``teleguide.data`` never needs to know the
simulation: data flows one way, sim -> data.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field

import numpy as np

from teleguide.data.columns import frame_columns
from teleguide.sim.monitor import Outcome
from teleguide.sim.operator import OperatorParams
from teleguide.teleop.methods import ExplorationConfig


@dataclass
class Episode:
    """A finished episode: identity, outcome, and its frames at the policy rate."""

    task: str
    method: str
    skill: str
    seed: int
    operator: OperatorParams
    outcome: Outcome
    frames: dict[str, np.ndarray] = field(repr=False)  # key -> (T, ...) arrays
    # Integral of |tau_hand|^2 over the episode (Nm^2 s), a workload proxy; None for the
    # methods without a leader (nothing is held).
    operator_effort: float | None = None
    exploration: ExplorationConfig = ExplorationConfig()  # torque on the leaders, if any
    # Tries at the task: 1, plus one for each recoverable miss the operator undid.
    attempts: int = 1
    # Times a watching expert took the leaders over (teleguide.sim.intervention); None
    # where no one watched.
    takeovers: int | None = None

    @property
    def event_frame(self) -> int | None:
        """Policy frame of the first irreversible event (``y^(H)`` is built on it)."""
        if self.outcome.event_time is None:
            return None
        stamps = self.frames["timestamp"]
        return min(int(np.searchsorted(stamps, self.outcome.event_time)), len(stamps) - 1)

    def summary(self) -> dict:
        """JSON-ready identity and outcome."""
        return {
            "task": self.task,
            "method": self.method,
            "skill": self.skill,
            "seed": self.seed,
            "outcome": "success" if self.outcome.success else "failure",
            "cause": self.outcome.cause,
            "duration_s": self.outcome.time,
            "event_time_s": self.outcome.event_time,
            "event_frame": self.event_frame,
            "attempts": self.attempts,
            **({} if self.takeovers is None else {"takeovers": self.takeovers}),
            "detail": self.outcome.detail,
            "operator": asdict(self.operator),
            **self.exploration.record(),
        }


def episode_frames(episode: Episode) -> dict[str, np.ndarray]:
    """The per-frame columns of one episode (without the dataset's index columns)."""
    return frame_columns(episode.frames, episode.outcome.success)


def episode_record(episode: Episode, operators: str) -> dict:
    """The per-episode metadata of one episode (JSON-ready scalars and strings)."""
    frame, event = episode.event_frame, episode.outcome.event_time
    success = episode.outcome.success
    return {
        "outcome": "success" if success else "failure",
        "cause": episode.outcome.cause,
        "failure_frame": -1 if frame is None or success else int(frame),
        "event_time_s": float("nan") if event is None else float(event),
        "duration_s": float(episode.outcome.time),
        "task": episode.task,
        "method": episode.method,
        "skill": episode.skill,
        "operators": operators,
        "seed": int(episode.seed),
        "attempts": int(episode.attempts),
        **({} if episode.takeovers is None else {"takeovers": int(episode.takeovers)}),
        "detail": episode.outcome.detail,
        "operator": json.dumps(asdict(episode.operator), sort_keys=True),
        **{k: float(v) for k, v in episode.exploration.record().items()},
    }
