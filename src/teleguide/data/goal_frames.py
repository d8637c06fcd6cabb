"""Object features read relative to the goal: each part's pose in its goal's frame.

A learner given only world poses can learn where parts *usually* succeed (a peg over the
spot where holes usually are), not where *this* episode's goal is: a value of the world
pose ranks states well on average and points the wrong way when the goal moves. The same
value given the offset of the part from its goal can be a function of that offset.

A task names its relations as :class:`GoalFrame` (part, goal, the goal point in the goal
body's frame). Per relation the features are the part's origin in the goal frame, less the
goal point (``R_goal^T (p_part - p_goal) - offset``, metres), then, where the goal is a
body, the part's orientation in the goal frame (a unit quaternion, ``w`` first). A goal
that is a site (a mark on the table) has no orientation: its frame is the world's.

They are computed from the world poses already among the object features, by
:func:`goal_frame_features`, so the simulation records them, a live session reads them
and a direction that moves a part (``teleguide.learn.value_gradient``) recomputes them
with one function. NumPy only.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from teleguide.errors import DatasetError

POSITION = ("x", "y", "z")
QUAT = ("qw", "qx", "qy", "qz")


@dataclass(frozen=True)
class GoalFrame:
    """One part read in its goal's frame (names are the object features' prefixes)."""

    part: str  # a tracked body
    goal: str  # a tracked body, or a goal site
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m, the goal point in its frame

    @property
    def prefix(self) -> str:
        """The prefix of this relation's feature names."""
        return f"{self.part}@{self.goal}"


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """The conjugate (inverse, for a unit quaternion) of ``w, x, y, z``."""
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The Hamilton product ``a b`` of two quaternions, ``w`` first."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def quat_matrix(q: np.ndarray) -> np.ndarray:
    """The rotation matrix of a quaternion ``w, x, y, z`` (normalised first)."""
    norm = float(np.linalg.norm(q))
    w, x, y, z = (np.asarray(q, dtype=float) / norm) if norm > 0 else (1.0, 0.0, 0.0, 0.0)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _has_orientation(goal: str, names: Sequence[str]) -> bool:
    return f"{goal}.qw" in names


def goal_frame_names(frames: Sequence[GoalFrame], names: Sequence[str]) -> list[str]:
    """The names of :func:`goal_frame_features`' entries, given the world features'
    ``names`` (which say whether each goal is a body or a site)."""
    out: list[str] = []
    for frame in frames:
        out += [f"{frame.prefix}.{a}" for a in POSITION]
        if _has_orientation(frame.goal, names):
            out += [f"{frame.prefix}.{a}" for a in QUAT]
    return out


def goal_frame_features(
    features: np.ndarray, names: Sequence[str], frames: Sequence[GoalFrame]
) -> np.ndarray:
    """Each relation's part pose in its goal's frame, from world object ``features``
    named by ``names`` (``<body>.x``, ``<body>.qw``, ``<site>.x``, ...)."""
    at = {n: i for i, n in enumerate(names)}

    def vec(prefix: str, suffixes: Sequence[str]) -> np.ndarray:
        keys = [f"{prefix}.{a}" for a in suffixes]
        missing = [k for k in keys if k not in at]
        if missing:
            raise DatasetError(f"goal frame needs object features {missing}; has {list(names)}")
        return np.asarray(features[[at[k] for k in keys]], dtype=float)

    parts: list[np.ndarray] = []
    for frame in frames:
        offset = vec(frame.part, POSITION) - vec(frame.goal, POSITION)
        if _has_orientation(frame.goal, names):
            goal_q, part_q = vec(frame.goal, QUAT), vec(frame.part, QUAT)
            local = quat_matrix(goal_q).T @ offset - np.asarray(frame.offset)
            relative = quat_multiply(quat_conjugate(goal_q), part_q)
            if relative[0] < 0:  # one of the two equal quaternions, w >= 0
                relative = -relative
            parts += [local, relative]
        else:
            parts.append(offset - np.asarray(frame.offset))
    return np.concatenate(parts) if parts else np.zeros(0)
