"""Observation features with memory: what one frame cannot show a failure warning.

Two failures a single frame hides:

- **A time-out.** Whether a state is doomed depends on how long is left: the same pose
  is fine early and a time-out late. A time-limited task is not Markov without the time
  (Pardo et al., "Time Limits in Reinforcement Learning", 2018), so a critic of the frame
  alone cannot rank a slow episode's last second. ``observation.elapsed`` is the seconds
  since the episode's first frame.
- **A load that builds up.** The followers' contact torques, sampled once per frame,
  chatter between zero and tens of Nm while a finger or a peg presses on something (the
  contact makes and breaks between samples), so the frame before an e-stop may read
  zero. ``observation.contact_load`` is each joint's ``|tau_ext|`` low-passed with a
  time constant of :data:`LOAD_TIME_CONSTANT_S`: a press that lasts reads as one.

Both are computed, by one recursion (:class:`History`), frame by frame in a live session
(:class:`LiveObservation`) and from the recorded ``timestamp`` and
``observation.contact_torque`` columns of a dataset, so a model trained on them reads the
same values when it runs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from teleguide.data.schema import (
    CONTACT,
    CONTACT_LOAD,
    ELAPSED,
    contact_vector,
    observation_vector,
)
from teleguide.errors import DatasetError

HISTORY_KEYS = (ELAPSED, CONTACT_LOAD)
# Long enough to bridge the contact's make-and-break between 25 fps samples (a few
# frames), short against the failure horizon H (1 s), so a load that ends fades in time.
LOAD_TIME_CONSTANT_S = 0.3


class History:
    """One episode's history features, updated once per frame (NumPy only)."""

    def __init__(self) -> None:
        self._start = 0.0
        self._last = 0.0
        self._load: np.ndarray | None = None

    def update(self, t: float, contact_torque: np.ndarray) -> dict[str, np.ndarray]:
        """The features at a frame recorded at time ``t`` (s) with the followers'
        contact torques ``contact_torque``; frames must come in time order."""
        t = float(t)
        magnitude = np.abs(np.asarray(contact_torque, np.float64))
        if not np.isfinite(magnitude).all():  # a bad reading is no load, not a spike
            magnitude = np.where(np.isfinite(magnitude), magnitude, 0.0)
        if self._load is None:  # the first frame
            self._start, self._load = t, magnitude.copy()
        else:
            dt = max(t - self._last, 0.0)
            alpha = 1.0 - math.exp(-dt / LOAD_TIME_CONSTANT_S)
            self._load = self._load + alpha * (magnitude - self._load)
        self._last = t
        return {ELAPSED: np.array([t - self._start]), CONTACT_LOAD: self._load.copy()}


class LiveObservation:
    """A learned model's observation, frame by frame in a live session: the features
    ``keys`` side by side (:func:`teleguide.data.schema.observation_vector`), with a
    :class:`History` kept only when ``keys`` name a feature with memory, so that a model
    that reads none costs its policy tick nothing more."""

    def __init__(self, keys: Sequence[str]) -> None:
        self.keys = tuple(keys)
        self._history = History() if any(k in HISTORY_KEYS for k in self.keys) else None

    def __call__(
        self,
        t: float,
        leader: dict[str, np.ndarray],
        follower: dict[str, np.ndarray],
        environment: np.ndarray,
        precursors: dict[str, np.ndarray] | None = None,
    ) -> np.ndarray:
        """The observation of the frame recorded at ``t`` (frames in time order), with
        the session frame's servo-rate ``precursors`` for keys that name them."""
        history = None
        if self._history is not None:
            history = self._history.update(t, contact_vector(follower))
        return observation_vector(leader, follower, environment, self.keys, history, precursors)


def history_columns(frames: dict[str, np.ndarray], where: str) -> dict[str, np.ndarray]:
    """Every history feature of one recorded episode, from its ``timestamp`` and
    ``observation.contact_torque`` columns (``where`` names the episode in errors)."""
    missing = [k for k in ("timestamp", CONTACT) if k not in frames]
    if missing:
        raise DatasetError(f"{where}: the history features need {missing}; has {sorted(frames)}")
    times = np.asarray(frames["timestamp"], np.float64).reshape(-1)
    contact = np.asarray(frames[CONTACT], np.float64).reshape(len(times), -1)
    history = History()
    rows = [history.update(t, c) for t, c in zip(times, contact, strict=True)]
    return {key: np.stack([row[key] for row in rows]) for key in HISTORY_KEYS}
