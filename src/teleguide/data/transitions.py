"""Training transitions ``(s, a, r, s', a', done, y^(H))`` from a loaded dataset."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np

from teleguide.data.history import HISTORY_KEYS, history_columns
from teleguide.data.labels import failure_within, step_rewards
from teleguide.data.reader import Dataset
from teleguide.data.schema import ACTION, CONTACT, ENVIRONMENT, STATE
from teleguide.errors import DatasetError


@dataclass(frozen=True)
class Transitions:
    """One row per frame. At an episode's last frame ``done = 1`` and ``s'``, ``a'``
    repeat ``s``, ``a`` (they are never bootstrapped from)."""

    observations: np.ndarray  # (N, obs_dim) float32
    actions: np.ndarray  # (N, act_dim) float32
    rewards: np.ndarray  # (N,) +1 / -1
    next_observations: np.ndarray
    next_actions: np.ndarray  # the dataset's next action (SARSA-style target)
    dones: np.ndarray  # (N,) 1.0 at the last frame of an episode
    failure_soon: np.ndarray  # (N,) y^(H)
    episode_index: np.ndarray  # (N,) int64
    frame_index: np.ndarray  # (N,) int64

    def __len__(self) -> int:
        return len(self.rewards)

    def select(self, mask: np.ndarray) -> Transitions:
        """The rows where ``mask`` holds (a boolean array or indices)."""
        return Transitions(**{f.name: getattr(self, f.name)[mask] for f in fields(self)})


def build_transitions(
    dataset: Dataset,
    horizon: int,
    observation_keys: Sequence[str] = (STATE, ENVIRONMENT),
    action_key: str = ACTION,
    episodes: Sequence[int] | None = None,
) -> Transitions:
    """Transitions of the given episodes (all by default); ``horizon`` is ``H`` in
    frames. The observation is the named features side by side; the features with memory
    (:mod:`teleguide.data.history`) are computed from each episode's recorded columns."""
    chosen = [e["episode_index"] for e in dataset.episodes] if episodes is None else episodes
    parts: dict[str, list[np.ndarray]] = {f.name: [] for f in fields(Transitions)}
    for index in chosen:
        frames = dataset.episode(index)
        if any(k in HISTORY_KEYS and k not in frames for k in observation_keys):
            frames = {**frames, **history_columns(frames, f"{dataset.root}, episode {index}")}
        missing = [k for k in (*observation_keys, action_key) if k not in frames]
        if missing:
            hint = ""
            if ENVIRONMENT in missing:  # a dataset of the real station: no object poses
                hint = f" (without object poses, observe {STATE} {CONTACT})"
            raise DatasetError(f"{dataset.root}: no feature {missing}; has {sorted(frames)}{hint}")
        obs = np.concatenate(
            [frames[k].reshape(len(frames[k]), -1) for k in observation_keys], axis=1
        ).astype(np.float32)
        act = frames[action_key].reshape(len(obs), -1).astype(np.float32)
        n = len(obs)
        label = dataset.labels[index]
        failure = label.failure_at(n)
        following = np.minimum(np.arange(n) + 1, n - 1)
        dones = np.zeros(n, dtype=np.float32)
        dones[-1] = 1.0
        parts["observations"].append(obs)
        parts["actions"].append(act)
        parts["rewards"].append(step_rewards(n, label.success))
        parts["next_observations"].append(obs[following])
        parts["next_actions"].append(act[following])
        parts["dones"].append(dones)
        parts["failure_soon"].append(failure_within(n, failure, horizon))
        parts["episode_index"].append(np.full(n, index, dtype=np.int64))
        parts["frame_index"].append(np.arange(n, dtype=np.int64))
    if not chosen:
        raise DatasetError("no episodes to build transitions from")
    return Transitions(**{k: np.concatenate(v) for k, v in parts.items()})
