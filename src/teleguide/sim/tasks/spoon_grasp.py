"""Spoon grasp: the right hand picks a steel spoon up by its raised neck, the left takes
it by the handle's end, and the right lets go.

Why two hands: a spoon lying bowl-up rests on the back of its bowl and the tip of its
handle, so the only part a parallel gripper can get its fingers round without scraping
the table is the neck, raised by the bowl's depth. That is where a person picks it up
with tongs; but a spoon is held by its handle's end, so the other hand takes it there in
the air and the first lets go (the paper's "pick, then re-grasp for a stable hold").

The spoon, a stainless tablespoon (assumed: tablespoons are sold at 17-19 cm and
30-45 g; masses below as 1 mm bowl and 2-3 mm strip of 7.9 g/cm^3 steel):

- bowl: a flattened ellipsoid 60 x 40 mm, 12 mm deep, 15.8 g;
- neck: 40 x 7 x 3 mm (the neck is cutlery's thickest part: it takes the bending),
  6.6 g; handle: 75 x 12 x 2 mm, 14.2 g; 17.3 cm and 36.6 g in all. Neck and handle are
  one straight strip sloping from the bowl's rim (11 mm up) to the tip on the table
  (about 5 degrees), as a spoon's bent neck lies.
- Steel on a wooden or laminate table: mu 0.3 (tables of dry friction give 0.2-0.6 for
  wood on metals, the low end for polished steel), set by explicit contact pairs so
  that the table's 0.8 (for the other tasks' objects) does not win MuJoCo's max-mixing.
  Against the rubber pads their own 1.2 applies, as in every task; against the arms'
  metal, 0.4 (steel on aluminium or steel, dry).

What goes wrong, from physics and the operator only. Fingertips that stop too high close
over the 3 mm strip or land on it (a visible miss: the spoon stays down as the hand
rises, and the hand tries again); too low, they press into the table, which stops the
arm dead, so collision detection trips even where the hand feels it. A left pinch
misjudged across the handle drags its end sideways while the right still holds the neck:
a strip held edge-on resists twisting only over its 3 mm, so it turns in the right's
pinch. Letting go with the right before the left has closed drops the spoon.
"""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np

from teleguide.sim.scene import SceneConfig
from teleguide.sim.script import Retry, Waypoint
from teleguide.sim.tasks.base import (
    DOWN_X,
    OBJECT_CONAFFINITY,
    OBJECT_CONTYPE,
    Task,
    TaskState,
    gripper_mask,
    held_bodies,
    set_free_pose,
    site_positions,
    tilt,
)

BOWL = (0.030, 0.020, 0.006)  # ellipsoid semi-axes (m): 60 x 40 mm, 12 mm deep
NECK = (0.020, 0.0035, 0.0015)  # half length, width, thickness
HANDLE = (0.0375, 0.006, 0.001)
STRIP_T = HANDLE[2]
RIM_Z = 0.011  # strip centreline where it leaves the bowl
JOIN = 0.028  # the strip starts this far behind the bowl's centre (inside its end)
MASSES = {"bowl": 0.0158, "neck": 0.0066, "handle": 0.0142}  # kg
STEEL_ON_TABLE = 0.3
# Strip slope: centreline from RIM_Z at the bowl to STRIP_T at the tip.
_STRIP_LEN = 2 * (NECK[0] + HANDLE[0])
SLOPE = float(np.arcsin((RIM_Z - STRIP_T) / _STRIP_LEN))
NECK_PINCH = 0.022  # m along the strip from the bowl: the neck's middle
END_PINCH = 0.012  # m from the handle's tip: the end site, which the left aims along
FINGER_CLEARANCE = 0.0035  # fingertips this far above the table at the neck pinch
REST = np.array([0.45, 0.0])  # nominal spoon centre (bowl at -y, towards the right arm)
# The left TCP this far in from the tip: its pads (6 cm long along the approach) then lie
# on the last 5.5 cm of the handle.
END_REACH = 0.025
# Left tool pointing along -y (along the handle, from its tip), fingers closing along x.
SIDE_MINUS_Y = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])


def _strip_point(s: float) -> tuple[float, float]:
    """(x, z) in the spoon frame of the strip's centreline ``s`` m from the bowl."""
    return -JOIN - s * np.cos(SLOPE), RIM_Z - s * np.sin(SLOPE)


def _pinch_height(pad_half_height: float) -> float:
    """TCP height above the neck site that leaves the fingertips at the clearance."""
    return pad_half_height + FINGER_CLEARANCE - _strip_point(NECK_PINCH)[1]


class SpoonGrasp(Task):
    """Pick up by the neck, re-grasp by the handle in the air, let go with the first.

    Recoverable: a pinch that closes over the strip or slips off as it lifts, leaving the
    spoon on the table (the right hand opens, rises, looks again and pinches again).
    Irreversible: the spoon lost in the air (slipped from a closed hand, or let go of
    before the other had it), turned steeply in a grasp, turned over or knocked off the
    table; an e-stop.
    """

    name = "spoon_grasp"
    description = "right picks a steel spoon up by its neck, left takes it by the handle"
    group = 2
    tracked_bodies = ("spoon",)

    def add_objects(self, spec: mujoco.MjSpec, scene: SceneConfig) -> None:
        """The spoon (bowl ellipsoid, neck and handle boxes) and its steel-on-table
        contact pairs."""
        spoon = spec.worldbody.add_body(name="spoon", pos=[*REST, scene.table_height])
        spoon.add_freejoint()
        steel = [0.78, 0.8, 0.83, 1]
        common = dict(
            friction=[0.4, 0.005, 0.0001],  # steel on the arms' metal
            contype=OBJECT_CONTYPE,
            conaffinity=OBJECT_CONAFFINITY,
            condim=4,
            rgba=steel,
            # Steel barely gives: its stiffer contacts dominate the mix (solmix), so that
            # pads squeezing the 7 mm neck sink in 0.05 mm, not 1 mm of its 3 mm edge
            # (which would turn the box-box normal and squirt the strip out).
            solref=[0.004, 1.0],
            solmix=100.0,
        )
        spoon.add_geom(
            name="spoon_bowl",
            type=mujoco.mjtGeom.mjGEOM_ELLIPSOID,
            pos=[0, 0, BOWL[2]],
            size=list(BOWL),
            mass=MASSES["bowl"],
            **common,
        )
        quat = [np.cos(-SLOPE / 2), 0, np.sin(-SLOPE / 2), 0]  # tip end down
        for part, (half_len, half_w, half_t), start in (
            ("neck", NECK, 0.0),
            ("handle", HANDLE, 2 * NECK[0]),
        ):
            x, z = _strip_point(start + half_len)
            spoon.add_geom(
                name=f"spoon_{part}",
                type=mujoco.mjtGeom.mjGEOM_BOX,
                pos=[x, 0, z],
                quat=quat,
                size=[half_len, half_w, half_t],
                mass=MASSES[part],
                **common,
            )
        for site, s in (("spoon_neck", NECK_PINCH), ("spoon_end", _STRIP_LEN - END_PINCH)):
            x, z = _strip_point(s)
            spoon.add_site(name=site, pos=[x, 0, z])
        spoon.add_site(name="spoon_bowl_c", pos=[0, 0, BOWL[2]])
        # Steel on the table and the floor by explicit pairs (their friction, not the
        # larger of the two geoms'); the default contacts with the world are excluded.
        spec.add_exclude(bodyname1="world", bodyname2="spoon")
        for part in ("bowl", "neck", "handle"):
            for ground in ("table", "floor"):
                spec.add_pair(
                    geomname1=f"spoon_{part}",
                    geomname2=ground,
                    condim=4,
                    friction=[STEEL_ON_TABLE, STEEL_ON_TABLE, 0.005, 0.0001, 0.0001],
                )

    def randomize(self, model, data, rng) -> None:
        """Spoon centre within +-3 cm of nominal, its axis within +-0.15 rad of the
        y axis (bowl towards the right arm): the closing pads turn it square."""
        xy = REST + rng.uniform(-0.03, 0.03, 2)
        yaw = -np.pi / 2 + rng.uniform(-0.15, 0.15)
        self._rest_z = self.scene.table_height
        set_free_pose(model, data, "spoon", [*xy, self._rest_z], yaw)
        self._spoon = model.body("spoon").id
        self._hands = {side: gripper_mask(model, (side,)) for side in ("left", "right")}
        # The finger servos of both hands: closed or not when the spoon was lost.
        self._servos = [
            model.actuator(f"{side}_finger_{f}_servo").id
            for side in ("left", "right")
            for f in ("a", "b")
        ]
        self._lifted = False
        self._lost: str | None = None  # how it left the hands in the air, once it did
        self._held_since: float | None = None

    def objects(self, model, data) -> dict[str, np.ndarray]:
        """The neck pinch point, the handle-end pinch point, and the bowl's centre."""
        return site_positions(data, ("spoon_neck", "spoon_end", "spoon_bowl_c"))

    def script(self) -> dict[str, list[Waypoint]]:
        """Right: over the neck, down until the fingertips are just off the table, pinch,
        lift 12 cm; after the left has closed, let go and withdraw. Left: over the
        handle's end once the spoon is up, down onto it, pinch, hold."""
        up = np.array([0, 0, 1.0])
        pinch = _pinch_height(self.scene.follower.gripper.finger_size[2]) * up
        table_z = self.scene.table_height

        def on_table(seen: dict[str, np.ndarray]) -> bool:
            """The spoon visibly stayed down when the hand rose (closed over it, or it
            slid out as it lifted)."""
            return bool(seen["spoon_neck"][2] < table_z + 0.04)

        right = [
            Waypoint(lambda s: s["spoon_neck"] + 0.08 * up, 0.0, rot=DOWN_X),
            Waypoint(
                lambda s: s["spoon_neck"] + pinch, 1.0, rot=DOWN_X, speed_scale=0.5, dwell=0.5
            ),
            Waypoint(
                lambda s: s["right_tcp"] + 0.12 * up,
                1.0,
                rot=DOWN_X,
                speed_scale=0.6,
                track=False,
                retry=Retry(
                    missed=on_table,
                    back_off=Waypoint(
                        lambda s: s["right_tcp"] + 0.03 * up, 0.0, rot=DOWN_X, track=False
                    ),
                    resume=0,  # over the neck again, re-aimed, down, pinch
                    cause="spoon_not_grasped",
                ),
            ),
            Waypoint(lambda s: s["right_tcp"], 1.0, rot=DOWN_X, after=("left", 1), track=False),
            Waypoint(lambda s: s["right_tcp"], 0.0, rot=DOWN_X, track=False, dwell=0.4),
            Waypoint(
                lambda s: s["right_tcp"] + np.array([0, -0.08, 0.04]),
                0.0,
                rot=DOWN_X,
                track=False,
            ),
        ]

        def along(reach: float) -> Callable[[dict[str, np.ndarray]], np.ndarray]:
            """A point ``reach`` m in from the end site, along the handle as seen."""

            def target(seen: dict[str, np.ndarray]) -> np.ndarray:
                axis = seen["spoon_neck"] - seen["spoon_end"]
                axis[2] = 0.0
                return seen["spoon_end"] + reach * axis / max(np.linalg.norm(axis), 1e-6)

            return target

        # The left comes along the handle from its tip, so that its wrist stays clear of
        # the right's and its pads lie along the handle rather than across it.
        left = [
            Waypoint(along(-0.10), 0.0, rot=SIDE_MINUS_Y, after=("right", 2)),
            Waypoint(
                along(END_REACH - END_PINCH),
                1.0,
                rot=SIDE_MINUS_Y,
                speed_scale=0.5,
                dwell=0.5,
            ),
            Waypoint(
                lambda s: s["left_tcp"], 1.0, rot=SIDE_MINUS_Y, after=("right", 4), track=False
            ),
            Waypoint(lambda s: s["left_tcp"], 1.0, rot=SIDE_MINUS_Y, track=False, dwell=1.5),
        ]
        return {"left": left, "right": right}

    def _touching(self, model, data) -> set[str]:
        """Which grippers touch the spoon now."""
        return {
            side for side, hand in self._hands.items()
            if self._spoon in held_bodies(model, data, hand)
        }  # fmt: skip

    def evaluate(self, model, data) -> TaskState:
        """Success: lifted, held by the left alone, within 0.5 rad of level, for 0.5 s.
        Failures: turned over on the table (knocked); turned steeply in a grasp while up;
        lost in the air and landed: slipped (out of a hand still closed on it) or dropped
        (let go before the other hand had it)."""
        spoon = self._spoon
        z = data.xpos[spoon][2] - self._rest_z
        up_tilt = tilt(data, spoon)  # its normal against the vertical: roll and pitch
        held = self._touching(model, data)
        if z > 0.04:
            self._lifted = True
        if not self._lifted:
            if up_tilt > 1.0:
                return TaskState(False, "spoon_flipped")
            return TaskState(False, None)
        if held and z > 0.03 and up_tilt > 1.0:
            return TaskState(False, "spoon_turned_in_grasp")
        if not held and z > 0.02 and self._lost is None:
            closed = any(data.ctrl[a] > 0.5 * model.actuator_ctrlrange[a, 1] for a in self._servos)
            self._lost = "spoon_slipped" if closed else "spoon_dropped"
        if not held and z < 0.015:
            return TaskState(False, self._lost or "spoon_dropped")
        stable = held == {"left"} and z > 0.05 and up_tilt < 0.5
        if not stable:
            self._held_since = None
            return TaskState(False, None)
        if self._held_since is None:
            self._held_since = float(data.time)
        return TaskState(bool(data.time - self._held_since >= 0.5), None)
