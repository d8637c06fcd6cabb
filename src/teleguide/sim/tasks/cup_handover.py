"""Cup handover: the left arm picks a cup, hands it to the right, which places it.

The cup is 64 mm across and the gripper opens 85 mm, so a top grasp that misjudges the
cup by more than a few millimetres lands a finger on the rim; the right hand takes the
cup from the side below the left fingers, and a release timed before the other hand has
closed drops it. Placing too low presses the cup into the table; too high, it falls.
"""

from __future__ import annotations

import mujoco
import numpy as np

from teleguide.data.goal_frames import GoalFrame
from teleguide.sim.scene import SceneConfig
from teleguide.sim.script import Retry, Waypoint
from teleguide.sim.tasks.base import (
    DOWN_Y,
    OBJECT_CONAFFINITY,
    OBJECT_CONTYPE,
    Task,
    TaskState,
    add_target,
    carry,
    gripper_mask,
    held_bodies,
    set_free_pose,
    site_positions,
    tilt,
)

CUP_R = 0.032
CUP_H = 0.13
# Right tool pointing along +y (towards the left arm), fingers closing along x.
SIDE_Y = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
PLACE_TOL = 0.015  # m from the target centre: a coaster, not the table


def _beside_target(seen: dict[str, np.ndarray]) -> bool:
    """The cup, still in hand, visibly set down beside the target rather than on it."""
    return bool(np.linalg.norm(seen["cup_bottom"][:2] - seen["target"][:2]) > 0.8 * PLACE_TOL)


class CupHandover(Task):
    """Pick, hand over between arms, place on a target.

    Recoverable: the cup set down beside the target while the right hand still holds it
    (lifted and placed again). Irreversible: the cup tipped, dropped, or let go of off
    the target; an e-stop.
    """

    name = "cup_handover"
    group = 2
    description = "left picks a cup, hands it to right, right places it on the target"
    tracked_bodies = ("cup",)
    goal_sites = ("target",)
    goal_frames = (GoalFrame("cup", "target"),)  # the cup's bottom from the mark's centre

    def add_objects(self, spec: mujoco.MjSpec, scene: SceneConfig) -> None:
        """A cup (a solid 250 g cylinder) and a target mark on the table."""
        cup = spec.worldbody.add_body(name="cup", pos=[0.45, 0.22, scene.table_height])
        cup.add_freejoint()
        cup.add_geom(
            name="cup_geom",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            pos=[0, 0, CUP_H / 2],
            size=[CUP_R, CUP_H / 2, 0],
            mass=0.25,  # a stainless steel cup, as in the paper
            friction=[0.8, 0.01, 0.001],
            rgba=[0.8, 0.82, 0.85, 1],
            contype=OBJECT_CONTYPE,
            conaffinity=OBJECT_CONAFFINITY,
            condim=4,
        )
        cup.add_site(name="cup_top", pos=[0, 0, CUP_H])
        cup.add_site(name="cup_bottom", pos=[0, 0, 0])
        add_target(spec, "target", [0.45, -0.22, scene.table_height + 0.0005], PLACE_TOL)

    def randomize(self, model, data, rng) -> None:
        """Cup and target each within +-2 cm of nominal."""
        z = self.scene.table_height + 0.0005
        cup_xy = np.array([0.45, 0.22]) + rng.uniform(-0.02, 0.02, 2)
        set_free_pose(model, data, "cup", [*cup_xy, z], rng.uniform(-np.pi, np.pi))
        target = np.array([0.45, -0.22]) + rng.uniform(-0.02, 0.02, 2) + self.goal_shift
        model.site("target").pos[:2] = target
        self._rest_z = z
        self._lifted = False
        self._fell = False
        self._hands = gripper_mask(model)

    def objects(self, model, data) -> dict[str, np.ndarray]:
        """Cup top and bottom centres, and the target centre."""
        return site_positions(data, ("cup_top", "cup_bottom", "target"))

    def script(self) -> dict[str, list[Waypoint]]:
        """Left: top grasp, lift, present at the handover point, release after the right
        has closed, retreat. Right: come in from the side under the left fingers, grasp,
        carry to the target, lower, release, back off."""
        up = np.array([0, 0, 1.0])
        handover = np.array([0.45, 0.0, self.scene.table_height + 0.14])  # cup bottom here

        def present(seen):  # move the hand so the cup bottom reaches the handover point
            return seen["left_tcp"] + (handover - seen["cup_bottom"])

        left = [
            Waypoint(lambda s: s["cup_top"] + 0.10 * up, 0.0, rot=DOWN_Y),
            Waypoint(lambda s: s["cup_top"] - 0.015 * up, 1.0, rot=DOWN_Y, speed_scale=0.5),
            Waypoint(lambda s: s["left_tcp"] + 0.10 * up, 1.0, rot=DOWN_Y, track=False),
            Waypoint(present, 1.0, rot=DOWN_Y, dwell=0.3),
            Waypoint(lambda s: s["left_tcp"], 0.0, rot=DOWN_Y, after=("right", 1), track=False),
            Waypoint(lambda s: s["left_tcp"] + 0.10 * up, 0.0, rot=DOWN_Y, track=False),
        ]
        # Right fingers this high on the cup: below the left pads, and high enough that
        # the wrist clears the table when the cup is set down.
        side_grasp = 0.065 * up
        back = np.array([0, -0.12, 0])

        right = [
            Waypoint(
                lambda s: s["cup_bottom"] + side_grasp + back, 0.0, rot=SIDE_Y, after=("left", 3)
            ),
            Waypoint(
                lambda s: s["cup_bottom"] + side_grasp, 1.0, rot=SIDE_Y, speed_scale=0.5, dwell=0.5
            ),
            Waypoint(
                lambda s: s["right_tcp"] + 0.04 * up,
                1.0,
                rot=SIDE_Y,
                after=("left", 4),
                track=False,
            ),
            Waypoint(carry("target", "cup_bottom", "right_tcp", 0.05), 1.0, rot=SIDE_Y),
            Waypoint(
                carry("target", "cup_bottom", "right_tcp", 0.004),
                1.0,
                rot=SIDE_Y,
                speed_scale=0.4,
                dwell=0.2,
                retry=Retry(
                    missed=_beside_target,
                    back_off=Waypoint(
                        lambda s: s["right_tcp"] + 0.04 * up, 1.0, rot=SIDE_Y, track=False
                    ),
                    resume=3,  # over the target again, re-aimed, and down
                    cause="cup_off_target",
                ),
            ),
            Waypoint(lambda s: s["right_tcp"], 0.0, rot=SIDE_Y, track=False, dwell=0.4),
            Waypoint(lambda s: s["right_tcp"] + 2 * back / 3, 0.0, rot=SIDE_Y, track=False),
        ]
        return {"left": left, "right": right}

    def evaluate(self, model, data) -> TaskState:
        """Success: upright on the target, let go of. Failures: tipped, dropped (it fell
        free from a hand), let go of off the target (set down off it but still held, it
        can be lifted and placed again)."""
        cup = model.body("cup").id
        z = data.xpos[cup][2]
        if z > self._rest_z + 0.04:
            self._lifted = True
        if tilt(data, cup) > 0.8:
            return TaskState(False, "cup_tipped")
        held = cup in held_bodies(model, data, self._hands)
        if self._lifted and not held and z > self._rest_z + 0.02:
            self._fell = True
        resting = abs(z - self._rest_z) < 0.01
        target = data.site("target").xpos
        on_target = np.linalg.norm(data.xpos[cup][:2] - target[:2]) < PLACE_TOL
        if self._lifted and resting and not on_target and not held:
            return TaskState(False, "cup_dropped" if self._fell else "cup_off_target")
        upright = tilt(data, cup) < 0.2
        return TaskState(
            bool(self._lifted and resting and on_target and upright and not held), None
        )
