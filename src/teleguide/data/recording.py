"""Episodes as a rerun recording (``.rrd``), written headless, from their dataset columns.

A recording holds one or more episodes, each under its own entity prefix (none for a
single replayed episode; ``episode_<K>`` for a collection; ``<task>/trial_<i>/<method>``
for an evaluation, so that one trial's methods sit side by side). Each lies on one
timeline, ``time``, in seconds from its own start: both arms' follower and leader joint
positions (and gripper, trigger), the contact torques, the leader torques,
``assist.q_norm``, ``assist.g`` and ``assist.tau_guide`` where they were recorded, every
camera's frames, and the outcome and failure frame as text events. Scalars go in as
columns (one call per entity, not per frame).

Whoever made the columns (a collection as it writes them, an evaluation's trials, a
dataset read back by ``teleguide replay``) logs them the same way. ``rerun`` (the ``viz``
extra) is imported only here, when a recording opens, so that the core never needs it.
Written for rerun-sdk 0.23 and later (``set_time``, ``Scalars``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import numpy as np

from teleguide.data.schema import CONTACT, IMAGES, LEADER_TORQUE, STATE
from teleguide.errors import ConfigError

TIMELINE = "time"
EVENTS = "events"
# Scalar features logged besides the joint positions: feature -> entity prefix ("" : the
# arm's side leads the path, as in ``left/contact_torque/joint1``).
VECTORS = {
    CONTACT: "contact_torque",
    LEADER_TORQUE: "leader_torque",
    "observation.contact_torque_peak": "contact_torque_peak",  # between frames
    "assist.tau_guide": "tau_guide",
}
SINGLE = {"assist.q_norm": "assist/q_norm", "assist.g": "assist/g"}


def require_rerun() -> ModuleType:
    """The rerun module, or a one-line refusal naming the extra."""
    try:
        import rerun as rr
    except ImportError:
        message = 'recordings need rerun (the viz extra): pip install -e ".[viz]"'
        raise ConfigError(message) from None
    return rr


def entity(name: str, group: str) -> str:
    """The entity path of one named entry: ``left_leader_joint3.pos`` in ``"joints"``
    is ``left/leader/joint3``; ``left_joint3.tau_ext`` in ``"contact_torque"`` is
    ``left/contact_torque/joint3``."""
    side, _, rest = name.partition("_")
    leader = rest.startswith("leader_")
    part = rest.removeprefix("leader_").split(".")[0]
    if group == "joints":
        return f"{side}/{'leader' if leader else 'follower'}/{part}"
    return f"{side}/{group}/{part}"


def scalar_entities(features: Mapping[str, dict]) -> dict[str, tuple[str, int]]:
    """Entity path -> (feature, column) of every scalar series logged for a dataset with
    these LeRobot ``features``."""
    out: dict[str, tuple[str, int]] = {}
    state = features.get(STATE, {}).get("names") or []
    for i, name in enumerate(state):
        if name.endswith(".pos"):  # positions only: the velocities would double the plots
            out[entity(name, "joints")] = (STATE, i)
    for key, group in VECTORS.items():
        if key in features:
            names = features[key].get("names") or []
            width = int(features[key]["shape"][0])
            for i in range(width):
                path = entity(names[i], group) if i < len(names) else f"{group}/{i}"
                out[path] = (key, i)
    for key, path in SINGLE.items():
        if key in features:
            out[path] = (key, 0)
    return out


@dataclass(frozen=True)
class EpisodeOutcome:
    """What the events of one logged episode say."""

    success: bool
    cause: str
    failure_frame: int | None  # first irreversible event; None for a success or unknown


class Recording:
    """A rerun recording streamed to a file (no viewer is spawned), one episode at a
    time: each under its own entity prefix, all on the ``time`` timeline in seconds from
    its own start, so that episodes (or the same trial under two methods) line up.

    Use it as a context manager: leaving it flushes and writes the footer rerun's reader
    needs, also when the run stops on an error."""

    def __init__(self, path: Path | str, recording_id: str) -> None:
        self.rr = require_rerun()
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.stream = self.rr.RecordingStream("teleguide", recording_id=recording_id)
        self.stream.save(self.path)
        self.episodes = 0

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Flush and finish the file."""
        self.stream.disconnect()

    def log_episode(
        self,
        prefix: str,
        columns: Mapping[str, np.ndarray],
        features: Mapping[str, dict],
        outcome: EpisodeOutcome,
        images: Mapping[str, np.ndarray] | None = None,
    ) -> None:
        """Log one episode's dataset ``columns`` (as :func:`teleguide.data.columns.
        frame_columns` builds them, or as a dataset reads them back) under ``prefix``
        ("" for none): its scalar series, ``images`` (camera -> (T, h, w, 3) frames) and
        the outcome and failure frame as events."""
        rr, rec = self.rr, self.stream
        length = len(columns["timestamp"])
        t = np.asarray(columns["timestamp"], dtype=np.float64).reshape(-1)
        base = prefix.strip("/") + "/" if prefix.strip("/") else ""
        times = [rr.TimeColumn(TIMELINE, duration=t)]
        for path, (key, column) in scalar_entities(features).items():
            if key not in columns:
                continue
            values = np.asarray(columns[key], dtype=np.float64).reshape(length, -1)[:, column]
            rec.send_columns(base + path, indexes=times, columns=rr.Scalars.columns(scalars=values))
        for camera, frames in (images or {}).items():
            for time, image in zip(t, frames, strict=True):
                rec.set_time(TIMELINE, duration=float(time))
                rec.log(f"{base}cameras/{camera}", rr.Image(image))
        self._log_events(base + EVENTS, t, outcome)
        self.episodes += 1

    def _log_events(self, path: str, t: np.ndarray, outcome: EpisodeOutcome) -> None:
        """The outcome at the last frame and the failure frame at its own."""
        if not len(t):
            return
        rr, rec = self.rr, self.stream
        failure = outcome.failure_frame
        if failure is not None and failure >= 0 and not outcome.success:
            rec.set_time(TIMELINE, duration=float(t[min(failure, len(t) - 1)]))
            rec.log(path, rr.TextLog(f"failure frame {failure}", level=rr.TextLogLevel.WARN))
        text = "success" if outcome.success else f"failure: {outcome.cause or 'unknown'}"
        rec.set_time(TIMELINE, duration=float(t[-1]))
        level = rr.TextLogLevel.INFO if outcome.success else rr.TextLogLevel.ERROR
        rec.log(path, rr.TextLog(text, level=level))


def camera_frames(columns: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Camera name -> frames of the ``observation.images.<camera>`` columns present."""
    prefix = IMAGES + "."
    return {k.removeprefix(prefix): v for k, v in columns.items() if k.startswith(prefix)}
