"""The final approach of a held part to its goal, read from the observation's object
features: where the part is off its goal, and which arms move it there.

Only the tasks whose failure hangs on a lateral placement have one: the peg over its hole
(the left hand presents the socket, the right carries the peg), the cup over its target
mark, and the uncapped pen over its target mark (the left hand carries it; a pen set down
beside the mark is one of `pen_uncap`'s failures). Diagnostics use it to ask whether a
suggested motion points toward the goal.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from teleguide.data.schema import ENVIRONMENT, STATE, observation_size, state_names
from teleguide.errors import ConfigError, check_name
from teleguide.robot.kinematics import ArmKinematics
from teleguide.sim.scene import SceneConfig
from teleguide.sim.tasks.peg_insert import SOCKET_H

# Arms whose tool motion moves the part relative to its goal, with the sign of that motion:
# the peg moves relative to a socket that the other hand holds; the cup's target is fixed.
CARRIERS: dict[str, tuple[tuple[str, int], ...]] = {
    "peg_insert": (("right", 1), ("left", -1)),
    "cup_handover": (("right", 1),),
    "pen_uncap": (("left", 1),),
}
WINDOW = 0.07  # m above the goal where the approach counts as final
# m above the goal where it ends: 2 mm, so that a part resting on or in its goal is not
# approaching it; a negative value follows the part into the hole.
FLOOR = 0.002
# m, largest lateral offset that still counts as approaching this goal: the pen's mark
# takes a pen within 6 cm of its centre, so one set down 6-7 cm off was approaching it.
REACH = {"peg_insert": 0.04, "cup_handover": 0.04, "pen_uncap": 0.10}
# m: below this lateral offset the direction toward the goal is mostly sensing noise.
MIN_OFFSET = 0.0015


def _rotate(quat: np.ndarray, v: np.ndarray) -> np.ndarray:
    out = np.zeros(3)
    mujoco.mju_rotVecQuat(out, v, quat)
    return out


def goal_error(
    task: str,
    features: np.ndarray,
    names: list[str],
    window: float = WINDOW,
    floor: float = FLOOR,
) -> np.ndarray | None:
    """Goal minus held part (m, world frame), or None unless the part is between ``floor``
    and ``window`` metres above its goal. ``features`` are the task's object features,
    named by ``names``."""
    check_name("task with goal geometry", task, sorted(CARRIERS))
    at = {n: i for i, n in enumerate(names)}

    def vec(body: str, part: str = "") -> np.ndarray:
        keys = [f"{body}.{part}{a}" for a in ("wxyz" if part else "xyz")]
        return features[[at[k] for k in keys]]

    if task == "peg_insert":
        hole = vec("socket") + _rotate(vec("socket", "q"), np.array([0, 0, SOCKET_H]))
        # Heights are in the world frame: the table top is at SceneConfig.table_height.
        err, lifted = hole - vec("peg"), vec("peg")[2] > SceneConfig().table_height + 0.1
    elif task == "cup_handover":
        err, lifted = vec("target") - vec("cup"), vec("cup")[1] < -0.1  # across the midline
    else:  # the pen's origin is its bottom; its holder is 25 cm from the mark, beyond reach
        err, lifted = vec("pen_target") - vec("pen"), True
    near = floor < -err[2] < window and np.linalg.norm(err[:2]) < REACH[task]
    return err if lifted and near else None


@dataclass(frozen=True)
class Layout:
    """Where the state and the object features sit in a model's observation."""

    state: slice
    environment: slice
    names: tuple[str, ...]  # the object features' names

    @classmethod
    def of(cls, keys: Sequence[str], names: Sequence[str]) -> Layout:
        """The layout of an observation made of ``keys`` with object features ``names``."""
        keys = list(keys)
        if STATE not in keys or ENVIRONMENT not in keys:
            raise ConfigError(f"agreement needs {STATE} and {ENVIRONMENT}; the model reads {keys}")
        start = {k: observation_size(keys[:i], len(names)) for i, k in enumerate(keys)}
        n_state = observation_size([STATE], len(names))
        return cls(
            slice(start[STATE], start[STATE] + n_state),
            slice(start[ENVIRONMENT], start[ENVIRONMENT] + len(names)),
            tuple(names),
        )


Moving = list[tuple[int, np.ndarray, str]]  # (sign, horizontal tool Jacobian, side)

_NAMES = state_names()
_JOINTS = {
    side: [_NAMES.index(f"{side}_joint{j}.pos") for j in range(1, 8)] for side in ("left", "right")
}


def follower_joints(state: np.ndarray) -> dict[str, np.ndarray]:
    """Each follower's joint positions, read from an ``observation.state`` vector."""
    return {side: state[index] for side, index in _JOINTS.items()}


def lateral_jacobians(task: str, kin: ArmKinematics, joint_pos: dict[str, np.ndarray]) -> Moving:
    """(sign, horizontal tool Jacobian, side) of each arm that carries the part or its goal:
    the part's lateral velocity relative to its goal is the signed sum of ``J dq``."""
    return [(sign, kin.jacobian(joint_pos[side])[:2], side) for side, sign in CARRIERS[task]]


def lateral_velocity(moving: Moving, joint_velocity: dict[str, np.ndarray]) -> np.ndarray:
    """The part's horizontal velocity relative to its goal (m/s), from each arm's joint
    velocities."""
    out = np.zeros(2)
    for sign, jacobian, side in moving:
        out += sign * jacobian @ joint_velocity[side]
    return out


def joints_for(moving: Moving, velocity: np.ndarray) -> dict[str, np.ndarray]:
    """Joint velocities that move the part at the horizontal ``velocity`` (m/s) relative
    to its goal, shared equally by the arms that carry it or the goal."""
    share = np.asarray(velocity, dtype=float) / len(moving)
    return {side: sign * np.linalg.pinv(jacobian) @ share for sign, jacobian, side in moving}
