"""A recorded episode's streams as dataset columns, whoever recorded it.

The simulation and the real station both run the session loop, whose policy-rate
frames (``teleguide.teleop.session.Frame``) this module stacks into streams and turns
into the dataset's columns, so that their datasets agree column for column. Only the
simulation has an ``environment_state`` stream (object poses); without one the columns
have no ``observation.environment_state`` either. Rendered cameras come as
``images.<camera>`` streams of (T, h, w, 3) uint8 frames and become the video columns
``observation.images.<camera>``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Protocol

import numpy as np

from teleguide.arms import SIDES
from teleguide.data.schema import (
    ACTION,
    ACTION_PARTS,
    ASSIST_FEATURES,
    CONTACT,
    DONE,
    ENVIRONMENT,
    IMAGES,
    INTERVENTION,
    LEADER_TORQUE,
    PRECURSORS,
    REWARD,
    STATE,
    STATE_PARTS,
    SUCCESS,
    precursor_keys,
)


class FrameLike(Protocol):
    """What one policy tick saw and did, as the session loop's ``Frame`` holds it (a
    protocol: the data layer does not import the loop)."""

    @property
    def t(self) -> float: ...
    @property
    def leader(self) -> Mapping[str, np.ndarray]: ...
    @property
    def follower(self) -> Mapping[str, np.ndarray]: ...
    @property
    def command(self) -> Mapping[str, np.ndarray]: ...
    @property
    def leader_torque(self) -> Mapping[str, np.ndarray]: ...
    @property
    def precursors(self) -> Mapping[str, np.ndarray]: ...


# Stream prefix -> the frame's dict it stacks.
STREAMS = (
    ("leader", "leader"),
    ("follower", "follower"),
    ("action", "command"),
    ("leader_torque", "leader_torque"),
    ("precursors", "precursors"),
)


def stack_frames(frames: Sequence[FrameLike]) -> dict[str, np.ndarray]:
    """The frames as streams: ``timestamp`` (s) and ``<prefix>.<key>`` (T, ...) arrays,
    e.g. ``follower.left_joint.tau_ext``."""
    out = {"timestamp": np.array([f.t for f in frames])}
    for prefix, attr in STREAMS:
        for key in getattr(frames[0], attr):
            out[f"{prefix}.{key}"] = np.array([getattr(f, attr)[key] for f in frames])
    return out


def frame_columns(streams: Mapping[str, np.ndarray], success: bool) -> dict[str, np.ndarray]:
    """The per-frame columns of one episode (without the dataset's index columns): the
    features of :func:`teleguide.data.schema.features`, ``observation.environment_state``
    only when there is an ``environment_state`` stream, and ``assist.*`` and the servo-rate
    precursors where recorded."""
    f = streams
    n = len(f["timestamp"])

    def stack(parts: list[str]) -> np.ndarray:
        return np.concatenate([f[p].reshape(n, -1) for p in parts], axis=1).astype(np.float32)

    state = [f"{g}.{s}_{k}" for s in SIDES for g, k in STATE_PARTS]
    reward = 1.0 if success else -1.0
    environment = {}
    if "environment_state" in f:
        environment[ENVIRONMENT] = np.asarray(f["environment_state"], np.float32).reshape(n, -1)
    assist = {k: np.asarray(f[k], dtype=np.float32) for k in ASSIST_FEATURES if k in f}
    images = {
        f"{IMAGES}.{k.removeprefix('images.')}": np.asarray(v, dtype=np.uint8)
        for k, v in f.items()
        if k.startswith("images.")
    }
    intervention = (
        {INTERVENTION: np.asarray(f[INTERVENTION], dtype=bool)} if INTERVENTION in f else {}
    )
    precursors = {
        key: stack([f"precursors.{k}" for k in precursor_keys(key)])
        for key in PRECURSORS
        if all(f"precursors.{k}" in f for k in precursor_keys(key))
    }
    done = np.zeros(n, dtype=bool)
    done[-1] = True
    return {
        STATE: stack(state),
        **environment,
        CONTACT: stack([f"follower.{s}_joint.tau_ext" for s in SIDES]),
        LEADER_TORQUE: stack([f"leader_torque.{s}_joint.effort" for s in SIDES]),
        **precursors,
        ACTION: stack([f"action.{s}_{k}" for s in SIDES for k in ACTION_PARTS]),
        REWARD: np.full(n, reward, dtype=np.float32),
        DONE: done,
        SUCCESS: done & success,
        "timestamp": np.asarray(f["timestamp"], dtype=np.float32),
        **assist,
        **intervention,
        **images,
    }
