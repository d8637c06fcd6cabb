"""Bowl opening: three lidded ceramic bowls in a row; one after another the left hand
holds a bowl by its lug while the right lifts the lid by its knob and sets it down on
the table, clear of the bowls.

Why two hands: the lid locates in the bowl by a lip with 2 mm of radial play, so a knob
grasp a few millimetres off centre, closing, pulls the lid, and through the lip the
bowl, towards the gripper's centre; a lift that is not quite straight drags the rim the
same way. A 300 g bowl on its foot gives way to either (and ceramic that tips over is
broken), so the left hand first pinches the lug on the bowl's side facing it, and lets go
only once the lid is clear of the rim. The paper's operator uses a dexterous hand; here
both keep the parallel gripper.

Sizes and physics (assumptions where no source is named):

- Bowls: 10 cm across, 7 cm high, 6 mm walls, 300 g with a 7 cm square foot (small
  lidded ceramic bowls are sold at 10-12 cm, 5-7 cm, 200-350 g); two lugs 3.6 cm out of
  the wall (a bar ending in a bead), 1.2 cm below the rim, on the sides facing the arms.
- Lids: a 5 mm plate 10.8 cm across resting on the rim, a lip inside the rim, a round
  knob 1.8 cm across and 2.5 cm high; 100 g (lids of such bowls weigh 60-120 g).
- Friction 0.4 ceramic on ceramic (glazed ceramic on itself runs 0.3-0.6 in handbook
  tables of ceramics and glass; mid-range) and 0.5 for the unglazed foot on the wooden
  table (set with contact priority, since MuJoCo otherwise takes the larger of the two
  values, the table's 0.8). The rubber pads keep their own 1.2.
- A lid is broken when it falls more than 3 cm below where a hand last held it (or
  where it lay): a glazed lid dropped onto a table or a rim chips at about that height,
  an assumption on the safe side. A bowl tilted past 0.4 rad goes over: broken too.

Recoverable: a knob grasp that visibly did not take the lid with it (the hand rose
without the knob; it opens, rises, looks again and grasps again).
Irreversible: a lid dropped or knocked off (broken), a lid put down on a bowl or tipped,
a bowl tipped or pushed more than 5 cm, an object off the table, an e-stop.
"""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np

from teleguide.sim.scene import SEAT_BIT, SceneConfig
from teleguide.sim.script import Retry, Waypoint
from teleguide.sim.tasks.base import (
    DOWN_X,
    OBJECT_CONAFFINITY,
    Task,
    TaskState,
    add_part,
    gripper_mask,
    held_bodies,
    set_free_pose,
    tilt,
)

Target = Callable[[dict[str, np.ndarray]], np.ndarray]
N_BOWLS = 3
BOWL_R = 0.05  # outer radius of the wall (apothem of the octagon)
WALL = 0.006
BOWL_H = 0.07
FOOT = 0.035  # half width of the square foot
FLOOR_T = 0.006
# A lug: a bar out of the wall ending in a bead, pinched by the bead. Flat pads on a
# bead push through its centre whatever the turn between hand and bowl; on a flat lug a
# degree of it puts the two pads on opposite corners, and their squeeze (70 N) twists
# and tips the bowl.
LUG = (0.010, 0.006, 0.005)  # bar half sizes: radial, tangential, thickness
BEAD = 0.011  # bead radius
BEAD_R = 0.075  # bead centre from the bowl axis
LUG_Z = BOWL_H - 0.012  # lug height: the pads pinching it stay under the lid
LID_R = 0.054  # covers the octagon's corners
PLATE_T = 0.005
LIP = (BOWL_R - WALL - 0.002, 0.004)  # radius (2 mm play), half height
KNOB = (0.009, 0.0125)  # radius, half height
# Tool centre when pinching the knob: the pad tips 5 mm above the plate.
KNOB_GRIP_Z = PLATE_T + 0.005 + 0.03
# Tool centre when pinching a lug: the pads' tips 10 mm off the wall (closer, a finger
# that misjudges depth closes on the wall and wedges the bowl aside), the bead's equator
# 15 mm in from the tips.
LUG_GRIP_R = BOWL_R + 0.010 + 0.03
SLOTS_X = (0.31, 0.44, 0.57)  # nominal bowl centres, near to far
SLOT_Y = -0.03
SET_ASIDE = np.array([0.0, -0.20, 0.0])  # where a lid goes down, from its bowl
CERAMIC, FOOT_ON_TABLE = 0.4, 0.5
DROP_H = 0.03  # m of fall that breaks a lid
# A bowl shoved this far has left its place: the gaps to its neighbours are 1-5 cm.
KNOCKED = 0.05
# s to wait, still, for the fingers to close before moving on: a squeeze timed late by
# up to 0.8 s (three novice standard deviations) still lands before the hand moves.
SQUEEZE = 0.8
# Left tool pointing along -y at the lug, fingers closing along x on its sides (closing
# vertically, the 11 cm gripper body would stand on the table).
PINCH = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])


def _at(name: str, offset: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> Target:
    """Waypoint target: a keypoint as seen, plus a fixed world offset."""
    shift = np.array(offset)

    def target(seen: dict[str, np.ndarray]) -> np.ndarray:
        return seen[name] + shift

    return target


def _lid_on(k: int) -> Callable[[dict[str, np.ndarray]], bool]:
    """The hand visibly came up without the lid of bowl ``k``: the fingers slipped off
    the knob (judged by hand against knob, not lid against rim: a lift stalled before
    it started is not a miss)."""

    def missed(seen: dict[str, np.ndarray]) -> bool:
        return bool(seen["right_tcp"][2] - seen[f"knob{k}"][2] > 0.02)

    return missed


class BowlOpen(Task):
    """Uncover three bowls in turn: one hand holds the bowl, the other takes the lid."""

    name = "bowl_open"
    group = 2
    description = "left holds each of three bowls by its lug, right lifts the lid and sets it aside"
    tracked_bodies = tuple(f"{p}{k}" for k in range(N_BOWLS) for p in ("bowl", "lid"))
    # Three lids in turn take an expert 28-38 s and a novice 40-56 s (the paper's own
    # Table I times for this group are longer still): 30 s would time out every trial
    # before physics decides anything.
    time_limit = 60.0

    def add_objects(self, spec: mujoco.MjSpec, scene: SceneConfig) -> None:
        """Three bowls (a foot, eight wall boxes, two lugs) each with a lid (a plate, a
        lip, a knob), lid seated."""
        box, cyl = mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_CYLINDER
        white, glaze = [0.92, 0.9, 0.85, 1], [0.35, 0.5, 0.6, 1]
        side = BOWL_R * np.tan(np.pi / 8)  # half length of an octagon side
        for k in range(N_BOWLS):
            bowl = spec.worldbody.add_body(
                name=f"bowl{k}", pos=[SLOTS_X[k], SLOT_Y, scene.table_height]
            )
            bowl.add_freejoint()
            # Only the foot touches the table (the walls stand 2 mm clear): few contacts.
            add_part(
                bowl, f"bowl{k}_foot", box, [0, 0, FLOOR_T / 2], [FOOT, FOOT, FLOOR_T / 2],
                0.10, white, FOOT_ON_TABLE, priority=1,
            )  # fmt: skip
            # The walls stop 0.5 mm under the rim: a seated lid rests on the seat below.
            half_h = (BOWL_H - 0.0025) / 2
            for i in range(8):
                yaw = i * np.pi / 4
                r = BOWL_R - WALL / 2
                add_part(
                    bowl,
                    f"bowl{k}_wall{i}",
                    box,
                    [r * np.cos(yaw), r * np.sin(yaw), 0.002 + half_h],
                    [WALL / 2, side, half_h],
                    0.022,
                    glaze,
                    CERAMIC,
                    quat=[np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)],
                )
            # The rim as a lid's plate feels it: a disk only lid plates collide with, 4
            # contact points instead of 4 per wall box (32), which cost 10x the physics.
            add_part(
                bowl,
                f"bowl{k}_seat",
                cyl,
                [0, 0, BOWL_H - 0.0015],
                [BOWL_R, 0.0015, 0],
                0.0,
                [0, 0, 0, 0],
                CERAMIC,
                contype=SEAT_BIT,
                conaffinity=0,
            )
            for j, sign in enumerate((1.0, -1.0)):
                add_part(
                    bowl, f"bowl{k}_lug{j}", box, [0, sign * (BOWL_R - 0.002 + LUG[0]), LUG_Z],
                    [LUG[1], LUG[0], LUG[2]], 0.004, glaze, CERAMIC,
                )  # fmt: skip
                add_part(
                    bowl, f"bowl{k}_bead{j}", mujoco.mjtGeom.mjGEOM_SPHERE,
                    [0, sign * BEAD_R, LUG_Z], [BEAD, 0, 0], 0.008, glaze, CERAMIC,
                )  # fmt: skip
            # Where the left tool centre goes to pinch the lug facing the left arm.
            bowl.add_site(name=f"lug{k}", pos=[0, LUG_GRIP_R, LUG_Z])
            bowl.add_site(name=f"rim{k}", pos=[0, 0, BOWL_H])
            lid = spec.worldbody.add_body(
                name=f"lid{k}", pos=[SLOTS_X[k], SLOT_Y, scene.table_height + BOWL_H]
            )
            lid.add_freejoint()
            add_part(
                lid, f"lid{k}_plate", cyl, [0, 0, PLATE_T / 2], [LID_R, PLATE_T / 2, 0],
                0.075, white, CERAMIC, conaffinity=OBJECT_CONAFFINITY | SEAT_BIT,
            )  # fmt: skip
            add_part(
                lid, f"lid{k}_lip", cyl, [0, 0, -LIP[1]], [LIP[0], LIP[1], 0], 0.012, white, CERAMIC
            )
            add_part(
                lid, f"lid{k}_knob", cyl, [0, 0, PLATE_T + KNOB[1]], [KNOB[0], KNOB[1], 0],
                0.013, glaze, CERAMIC,
            )  # fmt: skip
            lid.add_site(name=f"knob{k}", pos=[0, 0, KNOB_GRIP_Z])
            lid.add_site(name=f"lid{k}", pos=[0, 0, -2 * LIP[1]])  # its lowest point

    def randomize(self, model, data, rng) -> None:
        """Each bowl within +-1 cm (x, along the row) and +-2 cm (y) of its slot, turned
        by up to +-0.05 rad (set out with their lugs towards the arms; the operator sees
        positions, not turns, so its pinch does not follow a bowl's yaw); lids seated.
        Slots 13 cm apart keep 1 cm or more between bowls, and the 10.8 cm lids set down
        20 cm to the right of their bowls apart too; the far bowl is within both reaches."""
        z = self.scene.table_height + 0.0005
        self._start = np.zeros((N_BOWLS, 3))
        for k in range(N_BOWLS):
            xy = np.array([SLOTS_X[k], SLOT_Y]) + rng.uniform([-0.01, -0.02], [0.01, 0.02])
            yaw = rng.uniform(-0.05, 0.05)
            set_free_pose(model, data, f"bowl{k}", [*xy, z], yaw)
            set_free_pose(model, data, f"lid{k}", [*xy, z + BOWL_H], yaw)
            self._start[k] = [*xy, z]
        # Per lid: the height of its lowest point where a hand last held it or where it
        # last lay at rest (a fall from higher breaks it); and whether it has been lifted.
        self._held_z = np.full(N_BOWLS, z + BOWL_H - 2 * LIP[1])
        self._lifted = np.zeros(N_BOWLS, dtype=bool)
        self._fingers = gripper_mask(model, palm=False)

    def objects(self, model, data) -> dict[str, np.ndarray]:
        """Per bowl: the lug grip point, the rim's centre; per lid: the knob grip point
        and the lid's lowest point."""
        seen = {}
        for k in range(N_BOWLS):
            for name in (f"lug{k}", f"rim{k}", f"knob{k}", f"lid{k}"):
                seen[name] = data.site(name).xpos.copy()
        return seen

    def script(self) -> dict[str, list[Waypoint]]:
        """Per bowl, near to far. Left: in front of the lug, in, pinch, hold until the lid
        is up, let go, back out. Right (once the lug is held): over the knob, down,
        grasp, lift 4.5 cm, carry 20 cm to the right, lower to the table, let go, rise."""
        up = np.array([0, 0, 1.0])
        out = (0.0, 0.06, 0.0)  # the left hand comes in from +y
        left: list[Waypoint] = []
        right: list[Waypoint] = []
        for k in range(N_BOWLS):
            lug, knob = f"lug{k}", f"knob{k}"
            lk, rk = len(left), len(right)  # first index of this bowl's waypoints
            # Come in open, stop, then close where it stands: closing on the move (a
            # squeeze timed early) would carry the bowl along. Close and let go at the
            # lug as seen, not at "here": one's own hand is seen with the same
            # misjudgement, so a move to it would shift the held bowl by that much.
            at_lug = _at(lug)
            left += [
                Waypoint(_at(lug, out), 0.0, rot=PINCH),
                Waypoint(at_lug, 0.0, rot=PINCH, speed_scale=0.5, dwell=0.2),
                Waypoint(at_lug, 1.0, rot=PINCH, track=False, dwell=SQUEEZE),
                Waypoint(  # hold until the lid is clear of the rim
                    at_lug, 1.0, rot=PINCH, track=False, after=("right", rk + 3), dwell=0.1
                ),
                Waypoint(at_lug, 0.0, rot=PINCH, track=False, dwell=0.5),
                Waypoint(_at("left_tcp", (0.0, 0.06, 0.02)), 0.0, rot=PINCH, track=False),
            ]

            def set_down(lift: float, k: int = k) -> Target:
                def target(s: dict[str, np.ndarray]) -> np.ndarray:
                    # The table beside the bowl, judged from the bowl as seen.
                    spot = s[f"rim{k}"] + SET_ASIDE - BOWL_H * up
                    return spot + (s["right_tcp"] - s[f"lid{k}"]) + lift * up

                return target

            at_knob = _at(knob)
            right += [
                # Over the knob once the lug is held.
                Waypoint(_at(knob, (0, 0, 0.06)), 0.0, rot=DOWN_X, after=("left", lk + 2)),
                Waypoint(at_knob, 0.0, rot=DOWN_X, speed_scale=0.5, dwell=0.2),
                Waypoint(at_knob, 1.0, rot=DOWN_X, track=False, dwell=SQUEEZE),
                Waypoint(
                    _at(knob, (0, 0, 0.045)),
                    1.0,
                    rot=DOWN_X,
                    speed_scale=0.5,
                    track=False,
                    dwell=0.2,
                    retry=Retry(
                        missed=_lid_on(k),
                        back_off=Waypoint(
                            lambda s: s["right_tcp"] + 0.03 * up, 0.0, rot=DOWN_X, track=False
                        ),
                        resume=rk,  # over the knob again, re-aimed, down, grasp
                        cause="lid_not_lifted",
                    ),
                ),
                Waypoint(set_down(0.04), 1.0, rot=DOWN_X),
                Waypoint(set_down(0.004), 1.0, rot=DOWN_X, speed_scale=0.4, dwell=0.2),
                Waypoint(set_down(0.004), 0.0, rot=DOWN_X, track=False, dwell=0.5),
                Waypoint(lambda s: s["right_tcp"] + 0.06 * up, 0.0, rot=DOWN_X, track=False),
            ]
        return {"left": left, "right": right}

    def evaluate(self, model, data) -> TaskState:
        """Success: every lid let go of, flat on the table clear of every bowl, every
        bowl upright where it stood. Failures: a lid fallen (broken), put down on a
        bowl or tipped; a bowl tipped or pushed away."""
        table = self.scene.table_height
        bowls = [model.body(f"bowl{k}").id for k in range(N_BOWLS)]
        for k, bowl in enumerate(bowls):
            if tilt(data, bowl) > 0.4:
                return TaskState(False, "bowl_tipped")
            if np.linalg.norm(data.xpos[bowl][:2] - self._start[k, :2]) > KNOCKED:
                return TaskState(False, "bowl_knocked")
        held = held_bodies(model, data, self._fingers)
        done = True
        for k in range(N_BOWLS):
            lid = model.body(f"lid{k}").id
            low = float(data.site(f"lid{k}").xpos[2])
            resting = float(np.linalg.norm(data.cvel[lid])) < 0.05
            if lid in held or resting:  # where it is held, or where it lies now
                self._held_z[k] = low
            elif low < self._held_z[k] - DROP_H:  # falling, or fallen and bouncing
                return TaskState(False, "lid_dropped")
            if low > self._start[k, 2] + BOWL_H + 0.02:
                self._lifted[k] = True
            on_table = low < table + 0.01
            clear = all(
                np.linalg.norm(data.xpos[lid][:2] - data.xpos[b][:2]) > BOWL_R + LID_R
                for b in bowls
            )
            let_go = self._lifted[k] and lid not in held
            if let_go and resting:
                if tilt(data, lid) > 0.3:
                    return TaskState(False, "lid_tipped")
                if not (on_table and clear):
                    return TaskState(False, "lid_misplaced")  # on a bowl, a rim, a lid
            else:
                done = False
        return TaskState(done, None)
