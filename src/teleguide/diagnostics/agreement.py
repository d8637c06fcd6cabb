"""Direction agreement: how well a direction's correction points where the oracle's does.

For each frame of the final approach, a direction's correction ``a_assist - a_tele`` is
mapped through the carrying arms' Jacobians to the part's velocity relative to its goal,
and compared with the oracle's (:mod:`teleguide.diagnostics.oracle`) by their cosine: in
3-D, and across (the lateral components alone, what a placement hangs on). A frame where
either is zero has no cosine. Summaries pool the frames, with a bootstrap interval over
episodes (frames of one episode are not independent), the share of frames with a positive
cosine, and the same split by outcome.

The frames of interest are also split by whether the warning is above its alarm (where the
guidance is on) and, for the shifted-goal split, by whether the oracle points *away* from
where the goal usually is: a value that learned where goals usually are points the wrong
way there.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from teleguide.assist.model import AssistModel
from teleguide.data.history import HISTORY_KEYS, history_columns
from teleguide.data.schema import STATE, action_slices
from teleguide.diagnostics.approach import (
    MIN_OFFSET,
    WINDOW,
    Layout,
    follower_joints,
    goal_error,
)
from teleguide.diagnostics.oracle import PARTS, oracle_velocity, relative_velocity
from teleguide.robot.kinematics import ArmKinematics

MIN_SPEED = 1e-6  # m/s: a correction slower than this has no direction


def observations(frames: Mapping[str, np.ndarray], keys: Sequence[str], where: str) -> np.ndarray:
    """One episode's observations as a model reading ``keys`` sees them (T, obs_dim)."""
    if any(k in HISTORY_KEYS for k in keys):
        frames = {**frames, **history_columns(dict(frames), where)}
    n = len(frames[STATE])
    return np.concatenate([np.asarray(frames[k]).reshape(n, -1) for k in keys], axis=1)


@dataclass(frozen=True)
class Approach:
    """The final-approach frames of some episodes: where they are, and the oracle there."""

    rows: np.ndarray  # (M,) indices into the frames given
    oracle: np.ndarray  # (M, 3) m/s
    part: np.ndarray  # (M, 3) the part's position, world
    goal: np.ndarray  # (M, 3) its goal's


def approach_frames(
    task: str, layout: Layout, obs: np.ndarray, window: float | None = None
) -> Approach:
    """The frames of ``obs`` (N, obs_dim) in the final approach, with the oracle's
    velocity (``window``: metres above the goal where it starts; None: the default), less
    those whose part is within ``MIN_OFFSET`` of its goal's axis, where the direction to
    the goal is below what any sensing resolves."""
    w = WINDOW if window is None else window
    names = list(layout.names)
    rows, oracle, part, goal = [], [], [], []
    at = {n: i for i, n in enumerate(names)}
    body = [at[f"{PARTS[task]}.{a}"] for a in "xyz"]
    for i, x in enumerate(obs):
        features = x[layout.environment]
        err = goal_error(task, features, names, w)
        if err is None or np.linalg.norm(err[:2]) < MIN_OFFSET:
            continue  # a part on its goal's axis leaves no direction to agree on
        v = oracle_velocity(task, features, names, window=w)
        rows.append(i)
        oracle.append(v)
        part.append(features[body])
        goal.append(features[body] + err)
    return Approach(
        np.array(rows, dtype=np.int64),
        np.array(oracle, dtype=float).reshape(-1, 3),
        np.array(part, dtype=float).reshape(-1, 3),
        np.array(goal, dtype=float).reshape(-1, 3),
    )


def corrections(
    model: AssistModel, obs: np.ndarray, actions: np.ndarray, direction: str, batch: int = 512
) -> np.ndarray:
    """``a_assist - a_tele`` of ``direction`` at each frame (raw action units)."""
    out = []
    for i in range(0, len(obs), batch):
        s, a = obs[i : i + batch], actions[i : i + batch]
        out.append(np.asarray(model.evaluate(s, a, False, direction)[2], float) - a)
    return np.concatenate(out) if out else np.zeros((0, actions.shape[1]))


def cosines(
    task: str,
    layout: Layout,
    kin: ArmKinematics,
    obs: np.ndarray,
    correction: np.ndarray,
    oracle: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Per frame, the 3-D and the lateral cosine between the correction's part velocity
    and the oracle's (NaN where either has no direction)."""
    slices = action_slices()
    full, lateral = np.full(len(obs), np.nan), np.full(len(obs), np.nan)
    for i, (x, c, o) in enumerate(zip(obs, correction, oracle, strict=True)):
        joints = follower_joints(x[layout.state])
        v = relative_velocity(task, kin, joints, {s: c[slices[s]] for s in slices})
        full[i] = _cosine(v, o)
        lateral[i] = _cosine(v[:2], o[:2])
    return full, lateral


def _cosine(u: np.ndarray, v: np.ndarray) -> float:
    nu, nv = float(np.linalg.norm(u)), float(np.linalg.norm(v))
    if nu < MIN_SPEED or nv < MIN_SPEED:
        return float("nan")
    return float(u @ v / (nu * nv))


def summary(
    values: np.ndarray,
    episodes: np.ndarray,
    draws: int = 2000,
    seed: int = 0,
) -> dict[str, float]:
    """Pooled mean of ``values`` (NaN dropped) with a 95% bootstrap interval over episodes,
    the share above zero, and the counts of frames and episodes."""
    keep = np.isfinite(values)
    values, episodes = values[keep], episodes[keep]
    ids = np.unique(episodes)
    if len(ids) == 0:
        nan = float("nan")
        return {"mean": nan, "low": nan, "high": nan, "positive": nan, "frames": 0, "episodes": 0}
    sums = np.array([values[episodes == e].sum() for e in ids])
    counts = np.array([(episodes == e).sum() for e in ids])
    rng = np.random.default_rng(seed)
    pick = rng.integers(0, len(ids), size=(draws, len(ids)))
    means = sums[pick].sum(1) / counts[pick].sum(1)
    low, high = np.percentile(means, [2.5, 97.5])
    return {
        "mean": float(values.mean()),
        "low": float(low),
        "high": float(high),
        "positive": float((values > 0).mean()),
        "frames": len(values),
        "episodes": len(ids),
    }


def away_from_usual(approach: Approach, usual_goal: np.ndarray) -> np.ndarray:
    """Frames where the oracle's lateral direction points away from where the goal usually
    is (``usual_goal``, world): a value of where goals usually are points wrong there."""
    toward_usual = usual_goal[None, :2] - approach.part[:, :2]
    return np.einsum("ij,ij->i", approach.oracle[:, :2], toward_usual) < 0
