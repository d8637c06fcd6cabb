"""Pen uncapping: the left arm lifts a pen from its holder and holds it, the right pulls
the cap off along the pen axis, then the left sets the pen down on a target.

The cap is a press fit: a friction slide along the pen axis that lets go past 4 cm. The
pen stands in a holder with 3 mm of play, so a side grasp that misjudges it knocks it
against the holder walls; a cap grasp that lands on the cap's top presses the pen down
into the holder; a pull off the pen axis twists the pen in the left fingers.
"""

from __future__ import annotations

import mujoco
import numpy as np

from teleguide.data.goal_frames import GoalFrame
from teleguide.sim.scene import SceneConfig
from teleguide.sim.script import Retry, Waypoint
from teleguide.sim.tasks.base import (
    DOWN_Y,
    Task,
    TaskState,
    add_box,
    add_target,
    carry,
    set_free_pose,
    site_positions,
    tilt,
)

PEN_HALF = 0.008  # square cross-section half width (a whiteboard marker)
BODY_LEN = 0.10
CAP_LEN = 0.04
CAP_FIT = 6.0  # N of friction holding the cap on
CAP_OFF = 0.04  # m of slide at which the cap is off
HOLDER_IN = PEN_HALF + 0.003
HOLDER_H = 0.05
# Left tool pointing along -y (from the left arm towards the pen), fingers along x.
SIDE_MINUS_Y = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])
TARGET_TOL = 0.06


# Seen distance from the pen grip to the cap's top with the cap fully on.
_CAP_TOP_ON = BODY_LEN - 0.075 + CAP_LEN


def _still_capped(seen: dict[str, np.ndarray]) -> bool:
    """The cap visibly not pulled off yet (its grip slipped, or the pull stopped short)."""
    return bool(np.linalg.norm(seen["cap_top"] - seen["pen_grip"]) - _CAP_TOP_ON < CAP_OFF)


class PenUncap(Task):
    """Lift, uncap, set down: a pen held by one hand and pulled by the other.

    Recoverable: a cap pull that slips or stops short (the right hand lets go, grasps
    the cap again and pulls again). Irreversible: the pen dropped, or set down still
    capped, the pen twisted out of line in the left hand, the holder tipped; an e-stop.
    """

    name = "pen_uncap"
    group = 1
    description = "left lifts a pen from its holder, right pulls the cap off, pen set on target"
    tracked_bodies = ("pen", "cap", "holder")
    # The target mark, placed at random, as the camera shows it to the operator: without
    # it a learner cannot tell a pen set down on the mark from one set down beside it.
    goal_sites = ("pen_target",)
    # The cap in the pen's frame (one hand pulls it along the pen the other holds), the
    # pen in its holder's (it comes out along the holder's axis), and the pen's bottom
    # (its origin) from the target mark's centre.
    goal_frames = (
        GoalFrame("cap", "pen"),
        GoalFrame("pen", "holder"),
        GoalFrame("pen", "pen_target"),
    )

    def add_objects(self, spec: mujoco.MjSpec, scene: SceneConfig) -> None:
        """Holder (a heavy open square tube), pen, and its cap on a friction slide."""
        holder = spec.worldbody.add_body(name="holder", pos=[0.45, 0.15, scene.table_height])
        holder.add_freejoint()
        grey = [0.35, 0.35, 0.4, 1]
        wall, h = 0.004, HOLDER_H / 2
        off = HOLDER_IN + wall
        for i, (x, y, sx, sy) in enumerate(
            (
                (off, 0, wall, off + wall),
                (-off, 0, wall, off + wall),
                (0, off, HOLDER_IN, wall),
                (0, -off, HOLDER_IN, wall),
            )
        ):
            # Walls stand on the base, so only the base touches the table.
            add_box(
                holder, f"holder_wall{i}", [x, y, h + 0.004], [sx, sy, h - 0.002], 0.12, grey, 0.4
            )
        add_box(holder, "holder_floor", [0, 0, 0.002], [off + wall, off + wall, 0.002], 0.12, grey)
        pen = spec.worldbody.add_body(name="pen", pos=[0.45, 0.15, scene.table_height + 0.004])
        pen.add_freejoint()
        add_box(
            pen,
            "pen_body",
            [0, 0, BODY_LEN / 2],
            [PEN_HALF, PEN_HALF, BODY_LEN / 2],
            0.015,
            [0.1, 0.2, 0.7, 1],
        )
        pen.add_site(name="pen_grip", pos=[0, 0, 0.075])
        pen.add_site(name="pen_bottom", pos=[0, 0, 0])
        cap = pen.add_body(name="cap", pos=[0, 0, BODY_LEN])
        cap.add_joint(
            name="cap_slide",
            type=mujoco.mjtJoint.mjJNT_SLIDE,
            axis=[0, 0, 1],
            range=[0, 0.06],
            limited=mujoco.mjtLimited.mjLIMITED_TRUE,
            frictionloss=CAP_FIT,
            damping=1.0,
        )
        add_box(
            cap,
            "cap_geom",
            [0, 0, CAP_LEN / 2],
            [PEN_HALF + 0.001, PEN_HALF + 0.001, CAP_LEN / 2],
            0.005,
            [0.1, 0.1, 0.1, 1],
        )
        cap.add_site(name="cap_top", pos=[0, 0, CAP_LEN])
        add_target(spec, "pen_target", [0.56, -0.06, scene.table_height + 0.0005], TARGET_TOL)

    def randomize(self, model, data, rng) -> None:
        """Holder with pen within +-2 cm of nominal; target within +-2 cm, placed so the
        left wrist does not sweep the holder on its way there."""
        xy = np.array([0.42, 0.15]) + rng.uniform(-0.02, 0.02, 2)
        z = self.scene.table_height
        set_free_pose(model, data, "holder", [*xy, z + 0.0005])
        set_free_pose(model, data, "pen", [*xy, z + 0.0045])
        data.qpos[model.jnt_qposadr[model.joint("cap_slide").id]] = 0.0
        target = np.array([0.56, -0.06]) + rng.uniform(-0.02, 0.02, 2) + self.goal_shift
        model.site("pen_target").pos[:2] = target
        self._uncapped = False
        self._lifted = False
        self._rest_z = z + 0.0045

    def objects(self, model, data) -> dict[str, np.ndarray]:
        """Where to hold the pen, its bottom, the cap's top, and the target."""
        return site_positions(data, ("pen_grip", "pen_bottom", "cap_top", "pen_target"))

    def script(self) -> dict[str, list[Waypoint]]:
        """Left: side grasp, lift out of the holder, present; after the cap is off, carry
        to the target, lower, release, withdraw. Right: top grasp of the cap, pull it up
        along the pen, let go, withdraw."""
        up = np.array([0, 0, 1.0])
        side = np.array([0, 0.10, 0])  # the left hand comes in from +y
        present = np.array([0.45, 0.06, self.scene.table_height + 0.16])  # pen grip here

        def to_present(seen):
            return seen["left_tcp"] + (present - seen["pen_grip"])

        left = [
            Waypoint(lambda s: s["pen_grip"] + side, 0.0, rot=SIDE_MINUS_Y),
            Waypoint(lambda s: s["pen_grip"], 1.0, rot=SIDE_MINUS_Y, speed_scale=0.5),
            Waypoint(
                lambda s: s["left_tcp"] + 0.08 * up,
                1.0,
                rot=SIDE_MINUS_Y,
                speed_scale=0.5,
                track=False,
            ),
            Waypoint(to_present, 1.0, rot=SIDE_MINUS_Y, dwell=0.3),
            Waypoint(
                carry("pen_target", "pen_bottom", "left_tcp", 0.05),
                1.0,
                rot=SIDE_MINUS_Y,
                after=("right", 4),
            ),
            Waypoint(
                carry("pen_target", "pen_bottom", "left_tcp", 0.008),
                1.0,
                rot=SIDE_MINUS_Y,
                speed_scale=0.4,
                dwell=0.2,
            ),
            Waypoint(lambda s: s["left_tcp"], 0.0, rot=SIDE_MINUS_Y, track=False, dwell=0.3),
            Waypoint(lambda s: s["left_tcp"] + side, 0.0, rot=SIDE_MINUS_Y, track=False),
        ]
        right = [
            Waypoint(lambda s: s["cap_top"] + 0.10 * up, 0.0, rot=DOWN_Y, after=("left", 3)),
            Waypoint(lambda s: s["cap_top"] - 0.012 * up, 1.0, rot=DOWN_Y, speed_scale=0.5),
            Waypoint(  # pull: the press fit holds the cap with a few newtons
                lambda s: s["right_tcp"] + 0.06 * up,
                1.0,
                rot=DOWN_Y,
                speed_scale=0.4,
                track=False,
                expect_contact=True,
                retry=Retry(
                    missed=_still_capped,
                    back_off=Waypoint(  # let go of the cap and rise clear of it
                        lambda s: s["right_tcp"] + 0.03 * up, 0.0, rot=DOWN_Y, track=False
                    ),
                    resume=0,  # over the cap again, grasp, pull
                    cause="cap_not_removed",
                ),
            ),
            Waypoint(lambda s: s["right_tcp"], 0.0, rot=DOWN_Y, track=False, dwell=0.2),
            Waypoint(lambda s: s["right_tcp"] + 0.08 * up, 0.0, rot=DOWN_Y, track=False),
        ]
        return {"left": left, "right": right}

    def evaluate(self, model, data) -> TaskState:
        """Success: cap off, pen let go of and at rest on the target. Failures: the pen
        dropped or twisted out of line in the hand, the holder knocked over."""
        pen = model.body("pen").id
        slide = data.qpos[model.jnt_qposadr[model.joint("cap_slide").id]]
        if slide > CAP_OFF:
            self._uncapped = True
        z = data.xpos[pen][2]
        if z > self._rest_z + 0.05:
            self._lifted = True
        if tilt(data, model.body("holder").id) > 0.5:
            return TaskState(False, "holder_tipped")
        target = data.site("pen_target").xpos
        near = np.linalg.norm(data.xpos[pen][:2] - target[:2]) < TARGET_TOL
        on_table = z < self.scene.table_height + 0.03
        if self._lifted and on_table and not self._uncapped:
            return TaskState(False, "cap_not_removed")  # set down, or fell, still capped
        if self._lifted and on_table and not near:
            return TaskState(False, "pen_dropped")
        if self._lifted and not on_table and tilt(data, pen) > 0.6:
            return TaskState(False, "pen_twisted")
        resting = on_table and float(np.linalg.norm(data.cvel[pen])) < 0.05
        return TaskState(bool(self._uncapped and near and resting), None)
