"""Box opening: the left arm steadies a box, the right lifts its hinged lid past 120 deg.

The right hand pinches a fin on the lid and carries it round the hinge it sees, turning
its wrist with the lid, then lets go past the vertical so the lid falls open. Off the
arc, the fin slips out of the fingers and the lid falls back, or arm and hinge fight.
Lifting the lid pulls the box up at the hinge, so unless the left hand holds the box
down by its ledge the box tips or slides. Holding it down takes a light touch: pressing
through the ledge trips collision detection.
"""

from __future__ import annotations

import mujoco
import numpy as np

from teleguide.data.goal_frames import GoalFrame
from teleguide.sim.scene import SceneConfig
from teleguide.sim.script import Waypoint
from teleguide.sim.tasks.base import (
    DOWN_X,
    Task,
    TaskState,
    add_box,
    set_free_pose,
    tilt,
)

BOX = (0.06, 0.04, 0.03)  # half sizes of the base
LEDGE = (0.05, 0.045, 0.012)  # half sizes of the ledge on the box's +y side
LID_LEN = 2 * BOX[0]
OPEN_ANGLE = np.radians(120)
PAD_BELOW_TCP = 0.03  # fingertips are this far below the tool centre point
FIN = (0.02, 0.02, 0.004)  # half sizes of the fin on the lid's front edge
# Tool pointing +x into the fin, fingers closing vertically across it.
FRONT = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation by ``angle`` about a unit ``axis`` (Rodrigues)."""
    x, y, z = axis / np.linalg.norm(axis)
    k = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


class BoxOpen(Task):
    """Steady a box with one arm, open its hinged lid with the other.

    Irreversible: the box tipped or pushed more than 4 cm from where it stood (it is the
    steadying hand's whole job), the lid fallen back shut after being lifted, an e-stop.
    Nothing is retried here: a person could pinch the fin again after the lid falls
    back, but the script has no re-grasp of a moving lid yet, and it is the rarest
    cause (one novice failure in 40 under ``factr``).
    """

    name = "box_open"
    group = 1
    description = "left steadies a box by its ledge, right lifts the hinged lid past 120 deg"
    tracked_bodies = ("box", "lid")
    goal_frames = (GoalFrame("lid", "box"),)  # the lid in the box's frame: its hinge arc

    def add_objects(self, spec: mujoco.MjSpec, scene: SceneConfig) -> None:
        """A 300 g box with a ledge, and an 80 g lid on a damped hinge at its far edge."""
        box = spec.worldbody.add_body(name="box", pos=[0.45, 0.0, scene.table_height])
        box.add_freejoint()
        brown = [0.7, 0.55, 0.35, 1]
        add_box(box, "box_base", [0, 0, BOX[2]], BOX, 0.26, brown, 0.5)
        add_box(
            box,
            "box_ledge",
            [0, BOX[1] + LEDGE[1], LEDGE[2] + 0.001],  # clear of the table: fewer contacts
            LEDGE,
            0.04,
            [0.6, 0.45, 0.3, 1],
            0.5,
        )
        # Pressed towards its outer edge (to keep the arms apart) and the hinge side
        # (where lifting the lid pulls the box up).
        box.add_site(name="ledge_top", pos=[0.03, BOX[1] + 1.3 * LEDGE[1], 2 * LEDGE[2] + 0.001])
        lid = box.add_body(name="lid", pos=[BOX[0], 0, 2 * BOX[2]])
        lid.add_joint(
            name="lid_hinge",
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=[0, 1, 0],
            range=[0, np.radians(135)],
            limited=mujoco.mjtLimited.mjLIMITED_TRUE,
            damping=0.06,  # a card lid on a paper hinge falls open slowly
            frictionloss=0.003,
            armature=1e-4,
        )
        add_box(
            lid,
            "lid_plate",
            [-BOX[0], 0, 0.004],
            [BOX[0], BOX[1], 0.004],
            0.07,
            [0.75, 0.6, 0.4, 1],
        )
        # A thin fin sticking out of the lid's front edge, pinched across its thickness.
        add_box(
            lid,
            "lid_fin",
            [-LID_LEN - FIN[0], 0, 0.004],
            FIN,
            0.01,
            [0.5, 0.35, 0.2, 1],
            0.9,
        )
        # Where the tool centre goes: near the fin's tip, so that the 6 cm pads stay
        # clear of the box's front face.
        lid.add_site(name="fin_tip", pos=[-LID_LEN - 2 * FIN[0] - 0.002, 0, 0.004])
        box.add_site(name="hinge", pos=[BOX[0], 0, 2 * BOX[2]])
        box.add_site(name="hinge_end", pos=[BOX[0], BOX[1], 2 * BOX[2]])

    def randomize(self, model, data, rng) -> None:
        """Box within +-2 cm and +-0.1 rad of nominal, lid shut."""
        xy = np.array([0.45, -0.06]) + rng.uniform(-0.02, 0.02, 2)
        z = self.scene.table_height + 0.0005
        set_free_pose(model, data, "box", [*xy, z], rng.uniform(-0.1, 0.1))
        data.qpos[model.jnt_qposadr[model.joint("lid_hinge").id]] = 0.0
        self._start = np.array([*xy, z])
        fin = np.array([-LID_LEN - 2 * FIN[0] - 0.002, 0.004])  # in the lid frame
        self._fin_angle0 = float(np.arctan2(fin[1], -fin[0]))
        self._lifted = False

    def objects(self, model, data) -> dict[str, np.ndarray]:
        """Ledge top, top edge of the lid's fin, and the hinge."""
        return {
            "ledge_top": data.site("ledge_top").xpos.copy(),
            "fin_tip": data.site("fin_tip").xpos.copy(),
            "hinge": data.site("hinge").xpos.copy(),
            "hinge_end": data.site("hinge_end").xpos.copy(),
        }

    def script(self) -> dict[str, list[Waypoint]]:
        """Left: close, press lightly on the ledge, hold. Right: close, come in front of
        the tab, slide under it, lift it round the hinge, let it fall open, withdraw."""
        up = np.array([0, 0, 1.0])
        tip = PAD_BELOW_TCP * up

        left = [
            Waypoint(lambda s: s["ledge_top"] + tip + 0.08 * up, 1.0, rot=DOWN_X),
            Waypoint(
                lambda s: s["ledge_top"] + tip - 0.004 * up,
                1.0,
                rot=DOWN_X,
                speed_scale=0.4,
                dwell=0.5,
                expect_contact=True,
            ),
            Waypoint(
                lambda s: s["ledge_top"] + tip - 0.004 * up,
                1.0,
                rot=DOWN_X,
                after=("right", 10),  # until the lid has been let go
                dwell=0.5,
                expect_contact=True,
            ),
            Waypoint(lambda s: s["left_tcp"] + 0.08 * up, 1.0, rot=DOWN_X, track=False),
        ]

        def pinch_at(degrees):
            """The pinch point carried round the hinge, the wrist turned with the lid."""

            def target(seen):
                hinge, axis = seen["hinge"], seen["hinge_end"] - seen["hinge"]
                rel = seen["fin_tip"] - hinge
                # The fin was seen at the lid's current angle; carry it to ``degrees``.
                turn = _rotation(axis, np.radians(degrees) - self._seen_angle(seen))
                return hinge + turn @ rel

            return target

        def grip_rot(degrees):
            # A wrist turn about the nominal hinge axis; the box's small yaw is what the
            # compliance of the grasp has to take up.
            return _rotation(np.array([0, 1.0, 0]), np.radians(degrees)) @ FRONT

        back = np.array([-0.06, 0, 0])
        right = [
            Waypoint(lambda s: s["fin_tip"] + back + 0.05 * up, 0.0, rot=FRONT, after=("left", 1)),
            Waypoint(lambda s: s["fin_tip"] + back, 0.0, rot=FRONT, speed_scale=0.6),
            Waypoint(pinch_at(0), 1.0, rot=FRONT, speed_scale=0.4, dwell=0.4),
        ]
        for degrees in (20, 40, 60, 80, 100):
            right.append(
                Waypoint(
                    pinch_at(degrees),
                    1.0,
                    rot=grip_rot(degrees),
                    speed_scale=0.5,
                    track=False,
                    expect_contact=True,  # the lid's weight and hinge push back
                )
            )
        right += [
            Waypoint(lambda s: s["right_tcp"], 0.0, rot=grip_rot(100), track=False, dwell=0.1),
            # Pull the fingers straight back off the fin, out of the way of the falling lid.
            Waypoint(
                lambda s: s["right_tcp"] - 0.10 * grip_rot(100)[:, 2] + np.array([-0.05, 0, 0]),
                0.0,
                rot=grip_rot(100),
                track=False,
                speed_scale=2.0,
            ),
        ]
        return {"left": left, "right": right}

    def _seen_angle(self, seen: dict[str, np.ndarray]) -> float:
        """Lid angle as the operator sees it, from the fin's position about the hinge."""
        rel = seen["fin_tip"] - seen["hinge"]
        return float(np.arctan2(rel[2], -rel[0]) - self._fin_angle0)

    def lid_angle(self, model, data) -> float:
        """Opening of the lid, rad."""
        return float(data.qpos[model.jnt_qposadr[model.joint("lid_hinge").id]])

    def evaluate(self, model, data) -> TaskState:
        """Success: lid past 120 deg with the box where it was. Failures: the box
        tipped or pushed away, the lid dropped back shut after being lifted."""
        box = model.body("box").id
        if tilt(data, box) > 0.3:
            return TaskState(False, "box_tipped")
        if np.linalg.norm(data.xpos[box][:2] - self._start[:2]) > 0.04:
            return TaskState(False, "box_displaced")
        angle = self.lid_angle(model, data)
        if angle > np.radians(35):
            self._lifted = True
        elif self._lifted and angle < np.radians(5):
            return TaskState(False, "lid_dropped")
        return TaskState(bool(angle > OPEN_ANGLE), None)
