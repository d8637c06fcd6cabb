"""The goal-knowing correction: how simulator truth says the held part should move
relative to its goal in the final approach. A yardstick for learned directions and the
ceiling of what a perfect direction could add; never used by a method.

It reads the object features of the frame (the part and its goal, as
:func:`teleguide.diagnostics.approach.goal_error` does) and returns the part's velocity
relative to its goal (m/s, world frame), or None outside the final approach:

- across: toward the goal, ``GAIN`` per metre of lateral offset, capped at ``CAP``;
- along the vertical: while the part is misaligned by more than the task's tolerance and
  within ``CONTACT_BAND`` of the goal, *up* (hold back, in proportion to the misalignment
  beyond the tolerance): pressing a peg on the rim jams it or trips an e-stop, setting a
  cup down off its mark fails the placement. Aligned, it asks nothing vertical: going in
  is the operator's.

Tasks covered: ``peg_insert`` (the peg's bottom against the hole's top, the right hand
carrying the peg and the left the socket), ``cup_handover`` (the cup's bottom against its
target mark, the right hand carrying) and ``pen_uncap``'s placement (the pen's bottom
against its target mark, the left hand carrying; its cap pull and its lift out of the
holder have no oracle). ``box_open`` has none yet.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from teleguide.assist.model import AssistModel
from teleguide.data.schema import action_slices
from teleguide.diagnostics.approach import (
    CARRIERS,
    FLOOR,
    WINDOW,
    Layout,
    follower_joints,
    goal_error,
)
from teleguide.errors import check_name
from teleguide.robot.kinematics import ArmKinematics
from teleguide.sim.tasks import get_task
from teleguide.sim.tasks.cup_handover import PLACE_TOL
from teleguide.sim.tasks.peg_insert import HOLE_HALF, PEG_HALF
from teleguide.sim.tasks.pen_uncap import TARGET_TOL

GAIN = 6.0  # 1/s, lateral correction per metre of offset (the ceiling example's)
CAP = 0.03  # m/s, its largest speed
# m of lateral offset a part may have and still go in: the peg's clearance per side, the
# placement's tolerance as the operator's retry reads it.
TOLERANCE = {
    "peg_insert": HOLE_HALF - PEG_HALF,
    "cup_handover": 0.8 * PLACE_TOL,
    "pen_uncap": 0.8 * TARGET_TOL,
}
CONTACT_BAND = 0.015  # m above the goal where a misaligned part is about to touch it
TASKS = tuple(sorted(CARRIERS))
# The body each task's oracle moves.
PARTS = {"peg_insert": "peg", "cup_handover": "cup", "pen_uncap": "pen"}


def oracle_velocity(
    task: str,
    features: np.ndarray,
    names: Sequence[str],
    window: float = WINDOW,
    floor: float = FLOOR,
    gain: float = GAIN,
    cap: float = CAP,
    hold_back: bool = True,
) -> np.ndarray | None:
    """The part's velocity relative to its goal that the oracle asks for (m/s, world
    frame), or None outside the final approach (between ``floor`` and ``window`` metres
    above the goal); ``hold_back`` False leaves out the vertical part (lateral only)."""
    check_name("task with an oracle", task, TASKS)
    err = goal_error(task, features, list(names), window, floor)
    if err is None:
        return None
    lateral = gain * err[:2]
    lateral *= min(1.0, cap / max(float(np.linalg.norm(lateral)), 1e-12))
    beyond = float(np.linalg.norm(err[:2])) - TOLERANCE[task]
    near = -float(err[2]) < CONTACT_BAND
    up = cap * min(1.0, beyond / TOLERANCE[task]) if hold_back and beyond > 0 and near else 0.0
    return np.array([lateral[0], lateral[1], up])


def relative_velocity(
    task: str,
    kin: ArmKinematics,
    joint_pos: dict[str, np.ndarray],
    joint_velocity: dict[str, np.ndarray],
) -> np.ndarray:
    """The part's velocity relative to its goal (m/s, world frame) that the arms' joint
    velocities give, through each carrying arm's Jacobian."""
    out = np.zeros(3)
    for side, sign in CARRIERS[task]:
        out += sign * kin.jacobian(joint_pos[side])[:3] @ joint_velocity[side]
    return out


def joint_velocities(
    task: str,
    kin: ArmKinematics,
    joint_pos: dict[str, np.ndarray],
    velocity: np.ndarray,
    keep_orientation: bool = False,
) -> dict[str, np.ndarray]:
    """Joint velocities that move the part at ``velocity`` (m/s, world) relative to its
    goal, shared equally by the arms that carry it or the goal: the least joint motion
    that moves each tool so (``J_p^+``, the position rows), as the value-gradient direction
    asks; ``keep_orientation`` holds each tool's orientation too (``J^+`` of the 6-D
    Jacobian), which asks for larger joint motions that the anisotropic law resists."""
    carriers = CARRIERS[task]
    share = np.asarray(velocity, dtype=float) / len(carriers)
    rows = 6 if keep_orientation else 3
    target = np.zeros(rows)
    target[:3] = share
    return {
        side: sign * np.linalg.pinv(kin.jacobian(joint_pos[side])[:rows]) @ target
        for side, sign in carriers
    }


class OracleDirection:
    """A trained model's critic and warning with the oracle's direction: ``a_assist =
    a_tele + J_p^+ v`` (:func:`joint_velocities`), ``v`` the oracle's velocity (zero
    outside the final approach).
    Whatever direction the guidance asks for, the oracle's is what it gets: it measures
    the ceiling of a perfect direction, for the examples and benchmarks only.

    The approach here follows the part into its goal (``floor`` below the goal's top,
    where a peg jams), further than the agreement's frames do."""

    def __init__(
        self,
        model: AssistModel,
        task: str,
        gain: float = GAIN,
        cap: float = CAP,
        window: float = 0.10,
        floor: float = -0.03,
        hold_back: bool = True,
        keep_orientation: bool = False,
    ) -> None:
        check_name("task with an oracle", task, TASKS)
        self.keep_orientation = keep_orientation
        self.model, self.task, self.gain, self.cap = model, task, gain, cap
        self.window, self.floor, self.hold_back = window, floor, hold_back
        self.calibration, self.warning = model.calibration, model.warning
        self.obs_dim, self.act_dim = model.obs_dim, model.act_dim
        self.observation_keys = model.observation_keys
        self.directions = model.directions
        self.layout = Layout.of(model.observation_keys, get_task(task).feature_names())
        self.kin = ArmKinematics()

    def correction(self, s: np.ndarray) -> np.ndarray:
        """The oracle's joint-velocity correction (action units) for one observation."""
        out = np.zeros(self.act_dim)
        v = oracle_velocity(
            self.task,
            s[self.layout.environment],
            self.layout.names,
            self.window,
            self.floor,
            self.gain,
            self.cap,
            self.hold_back,
        )
        if v is None:
            return out
        joints = follower_joints(s[self.layout.state])
        mapped = joint_velocities(self.task, self.kin, joints, v, self.keep_orientation)
        for side, dq in mapped.items():
            out[action_slices()[side]] += dq
        return out

    def evaluate(
        self, s: np.ndarray, a: np.ndarray, failure: bool = True, direction: str = "actor"
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
        """The model's score of ``a``, and ``a`` plus the oracle's correction."""
        q, p, _ = self.model.evaluate(s, a, failure, self.model.directions[0])
        a = np.asarray(a, dtype=np.float64)
        return q, p, a + np.stack([self.correction(x) for x in np.asarray(s, np.float64)])
