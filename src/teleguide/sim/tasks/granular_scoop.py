"""Scooping (the paper's salt, rice and soybean tasks): the right hand takes a spoon by
its raised neck, scoops grain from a dish the left hand holds by its lug, carries it
nose up to a cup and tips it in.

Why two hands: the scoop pushes the grain along the dish's floor and heaps it against
the far side, and pushes the dish with it: a 300 g dish on a table gives way at about
1.5 N (foot friction 0.5), less than a spoon pressed along its floor. So the left hand
pinches the dish's lug (45 degrees down: its wrist stays outside the dish, clear of the
right's) and lets go once the spoon is out. The paper's operator uses a dexterous hand;
both hands keep the parallel gripper here.

The parts (:mod:`teleguide.sim.tasks.granular_parts`; assumptions where no source is
named):

- Spoon: a steel spoon with a squared concave bowl: a 1 mm flat base 52 x 36 mm, side
  and back rims 8 mm high (1 mm thick for contact; their mass, 3.3 g together, is that
  of 0.5 mm sheet), the front edge open and thin, as a spoon's, to slide under grain. A
  neck (60 x 7 x 3 mm) and handle (55 x 12 x 2 mm) strip rises from the back rim at
  29 degrees, as a ladle's or serving spoon's handle does: nose up in the dish, a
  flatter handle would dip into the dish's near side. 40.7 g, 17 cm (serving spoons:
  40-60 g). It lies on its base with the handle on a spoon rest (a ceramic bar on a
  block, 130 g, 4.9 cm up): the neck is 3 cm up, where the right hand pinches it from
  above (fingertips 4 mm under the strip's centreline). Steel on the arms' metal 0.4;
  its contacts stiff, as spoon_grasp's.
- Dish: a loaf-shaped ceramic dish, 300 g: a flat floor 10 x 4.4 cm (about the spoon's
  width, so that the grain lies in its path), four sides sloping out 40 degrees from
  vertical to a rim 16 x 10 cm inside, 4 cm high; a lug with a bead (bowl_open's) on the
  side facing the left arm. Cup: ceramic, 220 g, 8 cm across, 7.5 cm high, 5 mm walls.
- Ceramic on steel or ceramic 0.4, feet on the wooden table 0.5 (bowl_open's).
- Grain (each task's :class:`~teleguide.sim.tasks.granular_parts.Granule`): real grains
  are far more, and for salt far smaller, than a simulation on one core can step, so a
  kind is a few dozen grains at its own size, mass and friction. Their contacts are stiff
  (0.004 s): at MuJoCo's default a grain tipped 8 cm into the cup sank through its floor.
  The pile is settled once per kind in the dish alone and placed with the dish; resting
  islands sleep (MuJoCo's sleeping, tolerance 0.01), so grain nothing touches costs
  nothing, while grain in a held dish or spoon is in the arm's island and stays awake.

The script (:meth:`GranularScoop.script`): the spoon goes in nose down 0.2 rad at the
floor's middle, its edge aimed 3 mm into the floor (people press a spoon along the
bottom; aimed just over it, the edge lands on a grain and rides over the rest), pushes
along the floor to the far side, turns nose up 0.25 rad under the heap there, slowly
(the wrist turns half a radian while the hand moves a few centimetres), and lifts. It
is carried nose up (the grain rolls back against the back rim) to the cup, tipped nose
down 1 rad with its tip just inside the rim (grain falling from higher bounced out), and
backed out.

What goes wrong, from physics and the operator only. A push that rides high, or ends
short of the far side, takes too little (the operator sees it as it lifts and scoops
again); an edge misjudged low presses the spoon into the floor, which turns it in the
pinch or shoves the dish; the fingers, 9 cm behind the tip, catch the dish's side or the
grain if the hand comes in low or turns fast; a carry tipped nose down, or shaken,
rolls grain over the open front; a pour misjudged over the rim drops it beside the cup
(or knocks the cup over); a pinch misjudged high closes over the strip.

Recoverable: a pinch that left the spoon on the table; too little grain seen in the
spoon as it comes out (scoop again); too little seen in the cup after a pour (another
spoonful: the left hand has let the dish go by then).
Irreversible: grain spilled on the table past a share, the spoon dropped or turned in
the grasp, the bowl or the cup knocked or tipped, an object off the table, an e-stop.

Only soybeans are registered. Rice (60 capsules) and salt (60 coarse spheres) were
built on this base and an expert failed both (too little scooped: 60 grains cover a
fifth of the floor); they are on the branch ``wip/granular_scoop`` until a thin layer
can be scooped or more grains can be afforded (docs/results/outcomes.md, "The paper's ten tasks").
"""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np

from teleguide.sim.scene import SceneConfig
from teleguide.sim.script import Retry, Waypoint
from teleguide.sim.tasks.base import (
    DOWN_Y,
    Task,
    TaskState,
    gripper_mask,
    held_bodies,
    set_free_pose,
    sleeping,
    tilt,
)
from teleguide.sim.tasks.granular_parts import (
    BASE,
    BOWL_H,
    BOWL_WALL,
    CUP_FLOOR_T,
    CUP_H,
    CUP_R,
    CUP_WALL,
    FLOOR,
    NECK_PINCH,
    RIM,
    SIDE_H,
    Granule,
    add_bowl,
    add_cup,
    add_grains,
    add_spoon,
    rest_bar_centre,
    settled_pile,
    strip_point,
)

Target = Callable[[dict[str, np.ndarray]], np.ndarray]
# The spoon's bowl, its nose along +x: it scoops away from the arms, and the right
# wrist, leaning over as the nose dips, leans over the far side of the bowl while the
# left hand holds its lug on the side facing the left arm.
SPOON_AT = np.array([0.40, -0.25])
BOWL_AT = np.array([0.50, -0.06])
CUP_AT = np.array([0.33, -0.09])
# The fingertips this far below the neck's centreline when they pinch it: low enough
# to take the 3 mm strip whole, high enough that, the spoon turned nose up in the
# dish, they stay off its floor.
FINGER_BELOW = 0.004
KNOCKED = 0.03  # m a bowl or cup may be shoved before it has left its place
SPILL_SHARE = 0.15  # of all grains on the table: spilled
MARGIN = 1  # grains more than needed the operator wants to see in the spoon
SETTLE = 0.5  # s the delivery must hold (grain still falling in does not count yet)
SQUEEZE = 0.8  # s still for the fingers to close (bowl_open's)
# Left tool at the lug: pointing along -y and 45 degrees down, fingers closing along x.
# Straight down its wrist would hang over the bowl where the right hand scoops; level
# (as in bowl_open) the gripper would stand on the table at a 3 cm lug.
_H = 0.5**0.5
LUG_PINCH = np.array([[0.0, 1.0, 0.0], [_H, 0.0, -_H], [-_H, 0.0, -_H]])
# The scoop, in the dish's frame (tip offsets from the floor's centre, m; pitch nose
# down, rad). The dip starts as far back as the fingers, behind and below the spoon's
# heel, clear the near side; the push ends where the far side starts to rise.
DIP, DIP_X, EDGE_Z = 0.2, -0.015, -0.003
PUSH_X = FLOOR[0]
CARRY = -0.25  # nose up: the grain rolls back against the back rim, not out
POUR = 1.0
_NECK_X, _NECK_Z = strip_point(NECK_PINCH)
_NECK_TO_TIP = np.array([BASE[0] - _NECK_X, 0.0, -_NECK_Z])  # spoon frame


def _pitch(angle: float) -> np.ndarray:
    """The held spoon's frame in the world (level: the world's), pitched nose (+x) down
    by ``angle``: a turn about world y."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _seen_pitch(seen: dict[str, np.ndarray]) -> float:
    """The spoon's nose-down pitch as seen, from its neck and its tip."""
    d = seen["spoon_tip"] - seen["spoon_neck"]
    rest = np.arctan2(-_NECK_TO_TIP[2], _NECK_TO_TIP[0])
    return float(np.arctan2(-d[2], np.hypot(d[0], d[1])) - rest)


def _tip_at(point: Target, pitch: float) -> Target:
    """Tool target that puts the spoon's tip at ``point`` with the spoon pitched by
    ``pitch``, keeping the offset at which the hand holds it, as seen."""
    turned = _pitch(pitch)

    def target(seen: dict[str, np.ndarray]) -> np.ndarray:
        held = _pitch(_seen_pitch(seen)).T @ (seen["right_tcp"] - seen["spoon_neck"])
        return point(seen) - turned @ _NECK_TO_TIP + turned @ held

    return target


def _at(name: str, offset=(0.0, 0.0, 0.0)) -> Target:
    shift = np.array(offset, dtype=float)

    def target(seen: dict[str, np.ndarray]) -> np.ndarray:
        return seen[name] + shift

    return target


class GranularScoop(Task):
    """Pick the spoon up, scoop from the held bowl, tip the grain into the cup."""

    granule: Granule
    group = 2
    tracked_bodies = ("spoon", "bowl", "cup")
    # An expert takes 13-17 s for one spoonful; a second or third scoop, or a second
    # spoonful, and a novice's slower pace take 30-40 s: the data's 30 s would cut those
    # off before physics decides them.
    time_limit = 45.0

    def __init__(self, scene: SceneConfig = SceneConfig()) -> None:
        super().__init__(scene)
        self._grain_names = tuple(f"grain{k}" for k in range(self.granule.count))

    def add_objects(self, spec: mujoco.MjSpec, scene: SceneConfig) -> None:
        """Spoon, bowl, cup, and the grains (placed in the bowl by ``randomize``)."""
        sleeping(spec)
        z = scene.table_height
        add_spoon(spec, [*SPOON_AT, z])
        add_bowl(spec, [*BOWL_AT, z])
        add_cup(spec, [*CUP_AT, z])
        add_grains(spec, self.granule, [*BOWL_AT, z + BOWL_H])

    def randomize(self, model, data, rng) -> None:
        """Spoon within +-2 cm and +-0.1 rad of its place (the closing pads turn it
        square), bowl and cup within +-1.5 cm, the bowl turned by up to +-0.05 rad with
        its settled pile of grain."""
        z = self.scene.table_height
        spoon_xy = SPOON_AT + rng.uniform(-0.02, 0.02, 2)
        spoon_yaw = rng.uniform(-0.1, 0.1)
        set_free_pose(model, data, "spoon", [*spoon_xy, z], spoon_yaw)
        bar_x = rest_bar_centre()[0]
        rest_xy = spoon_xy + bar_x * np.array([np.cos(spoon_yaw), np.sin(spoon_yaw)])
        set_free_pose(model, data, "spoon_rest", [*rest_xy, z], spoon_yaw)
        bowl_xy = BOWL_AT + rng.uniform(-0.015, 0.015, 2)
        yaw = rng.uniform(-0.05, 0.05)
        set_free_pose(model, data, "bowl", [*bowl_xy, z + 0.0005], yaw)
        cup_xy = CUP_AT + rng.uniform(-0.015, 0.015, 2)
        set_free_pose(model, data, "cup", [*cup_xy, z + 0.0005])
        pile = settled_pile(self.granule)
        turn = np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, turn)
        origin = np.array([*bowl_xy, z + 0.0005])
        for k, name in enumerate(self._grain_names):
            jnt = model.body(name).jntadr[0]
            adr, dadr = model.jnt_qposadr[jnt], model.jnt_dofadr[jnt]
            data.qpos[adr : adr + 3] = origin + rot.reshape(3, 3) @ pile[k, :3]
            mujoco.mju_mulQuat(data.qpos[adr + 3 : adr + 7], turn, pile[k, 3:])
            data.qvel[dadr : dadr + 6] = 0.0
        self._grains = np.array([model.body(n).id for n in self._grain_names])
        self._spoon, self._bowl, self._cup = (model.body(n).id for n in ("spoon", "bowl", "cup"))
        self._gripper = model.body("right_gripper").id
        self._start = {"bowl": origin.copy(), "cup": np.array([*cup_xy, z])}
        self._right_hand = gripper_mask(model, ("right",))
        self._lifted = False
        self._delivered_since: float | None = None

    # --- where the grain is ------------------------------------------------------------
    def shares(self, model, data) -> dict[str, float]:
        """Share of the grains in the bowl, in the spoon, in the cup, and on the table."""
        return {k: float(v.mean()) for k, v in self._where(data).items()}

    def _where(self, data) -> dict[str, np.ndarray]:
        pos = data.xpos[self._grains]
        table = self.scene.table_height
        size = self.granule.size

        def local(body: int) -> np.ndarray:
            return (pos - data.xpos[body]) @ data.xmat[body].reshape(3, 3)

        in_bowl = local(self._bowl)
        bowl = (np.abs(in_bowl[:, :2]) < np.add(RIM, BOWL_WALL)).all(axis=1) & (
            in_bowl[:, 2] < BOWL_H + size
        )
        in_cup = local(self._cup)
        cup = (
            (np.abs(in_cup[:, :2]).max(axis=1) < CUP_R - CUP_WALL)
            & (in_cup[:, 2] > CUP_FLOOR_T - 0.001)
            & (in_cup[:, 2] < CUP_H)
        )
        in_spoon = local(self._spoon)
        spoon = (
            (np.abs(in_spoon[:, 0]) < BASE[0])
            & (np.abs(in_spoon[:, 1]) < BASE[1])
            & (in_spoon[:, 2] > 0)
            & (in_spoon[:, 2] < 2 * BASE[2] + SIDE_H + size)
        )
        table_ = (pos[:, 2] < table + size) & ~bowl & ~cup
        return {"bowl": bowl, "spoon": spoon & ~bowl, "cup": cup, "table": table_}

    def features(self, model, data) -> np.ndarray:
        """The rigid bodies' poses, then the grain as four shares and its centroid."""
        shares = self.shares(model, data)
        centroid = data.xpos[self._grains].mean(axis=0)
        return np.concatenate([super().features(model, data), list(shares.values()), centroid])

    def feature_names(self) -> list[str]:
        names = super().feature_names()
        names += [f"grain.in_{k}" for k in ("bowl", "spoon", "cup", "table")]
        return names + [f"grain.centroid.{a}" for a in "xyz"]

    def objects(self, model, data) -> dict[str, np.ndarray]:
        """The spoon's neck, tip and bowl centre; the bowl's lug grip point and floor
        centre; the cup's floor centre and rim centre; every grain."""
        names = ("spoon_neck", "spoon_tip", "spoon_c", "bowl_lug", "bowl_c", "cup_c", "cup_rim")
        seen = {name: data.site(name).xpos.copy() for name in names}
        for name, body in zip(self._grain_names, self._grains, strict=True):
            seen[name] = data.xpos[body].copy()
        return seen

    def _seen_in_spoon(self, seen: dict[str, np.ndarray]) -> int:
        """Grains the operator sees in the spoon."""
        rot = _pitch(_seen_pitch(seen))
        grains = np.array([seen[n] for n in self._grain_names]) - seen["spoon_c"]
        local = grains @ rot
        inside = (np.abs(local[:, 0]) < BASE[0]) & (np.abs(local[:, 1]) < BASE[1])
        inside &= (local[:, 2] > -0.003) & (local[:, 2] < SIDE_H + self.granule.size)
        return int(inside.sum())

    def _seen_in_cup(self, seen: dict[str, np.ndarray]) -> int:
        """Grains the operator sees in the cup."""
        grains = np.array([seen[n] for n in self._grain_names]) - seen["cup_c"]
        inside = (np.abs(grains[:, :2]) < CUP_R - CUP_WALL).all(axis=1)
        inside &= (grains[:, 2] > -0.003) & (grains[:, 2] < CUP_H)
        return int(inside.sum())

    # --- the operator's plan --------------------------------------------------------------
    def script(self) -> dict[str, list[Waypoint]]:
        """Left: in front of the lug, in, pinch, hold until the spoon is out of the bowl,
        let go, back out. Right: pinch the spoon's neck and lift it; once the lug is held,
        dip the tip into the grain nose down, push it through the grain while levelling,
        tip it nose up and lift (again, if it sees too little in it); over the cup, tip
        it nose down, hold, level and withdraw."""
        up = np.array([0, 0, 1.0])
        pinch = (self.scene.follower.gripper.finger_size[2] - FINGER_BELOW) * up
        table_z = self.scene.table_height
        wanted = self.granule.delivered
        granule_size = self.granule.size

        def on_table(seen: dict[str, np.ndarray]) -> bool:
            return bool(seen["spoon_neck"][2] < table_z + 0.04)

        def too_little(seen: dict[str, np.ndarray]) -> bool:
            return self._seen_in_spoon(seen) < wanted + MARGIN

        def short(seen: dict[str, np.ndarray]) -> bool:
            return self._seen_in_cup(seen) < wanted

        def rot(pitch: float) -> np.ndarray:
            return _pitch(pitch) @ DOWN_Y

        lift = Waypoint(lambda s: s["right_tcp"] + 0.03 * up, 1.0, rot=rot(CARRY), track=False)
        right = [
            Waypoint(lambda s: s["spoon_neck"] + 0.08 * up, 0.0, rot=DOWN_Y),
            Waypoint(
                lambda s: s["spoon_neck"] + pinch, 1.0, rot=DOWN_Y, speed_scale=0.5, dwell=0.5
            ),
            Waypoint(
                lambda s: s["right_tcp"] + 0.10 * up,
                1.0,
                rot=DOWN_Y,
                speed_scale=0.6,
                track=False,
                retry=Retry(
                    missed=on_table,
                    back_off=Waypoint(
                        lambda s: s["right_tcp"] + 0.03 * up, 0.0, rot=DOWN_Y, track=False
                    ),
                    resume=0,
                    cause="spoon_not_grasped",
                ),
            ),
            # 3: over the near half of the dish's floor, nose down, once it is held.
            Waypoint(
                _tip_at(_at("bowl_c", (DIP_X, 0, 0.05)), DIP), 1.0, rot=rot(DIP), after=("left", 2)
            ),
            Waypoint(  # dip: the front edge just over the grain (landing on it, the
                # edge would sit on a grain and ride over the rest)
                _tip_at(_at("bowl_c", (DIP_X, 0, EDGE_Z + granule_size)), DIP),
                1.0,
                rot=rot(DIP),
                speed_scale=0.5,
                expect_contact=True,
            ),
            Waypoint(  # push down and along the floor, sliding under the grain, which
                # heaps against the far side
                _tip_at(_at("bowl_c", (PUSH_X, 0, EDGE_Z)), DIP),
                1.0,
                rot=rot(DIP),
                speed_scale=0.5,
                expect_contact=True,
            ),
            Waypoint(  # turn nose up under the heap, the edge on the far slope, slowly:
                # the hand moves little, the wrist turns half a radian
                _tip_at(_at("bowl_c", (PUSH_X + 0.005, 0, EDGE_Z + 0.02)), CARRY),
                1.0,
                rot=rot(CARRY),
                speed_scale=0.2,
                expect_contact=True,
            ),
            Waypoint(
                _tip_at(_at("bowl_c", (PUSH_X + 0.005, 0, 0.045)), CARRY),
                1.0,
                rot=rot(CARRY),
                speed_scale=0.5,
            ),
            Waypoint(  # 8: out of the dish; scoop again if it sees too little
                lambda s: s["right_tcp"] + 0.08 * up,
                1.0,
                rot=rot(CARRY),
                speed_scale=0.5,
                track=False,
                dwell=0.4,
                retry=Retry(missed=too_little, back_off=lift, resume=3, cause="too_little_scooped"),
            ),
            # 9: over the cup, nose up; tip the grain out over the front edge; withdraw.
            Waypoint(_tip_at(_at("cup_rim", (0.0, 0, 0.05)), CARRY), 1.0, rot=rot(CARRY)),
            Waypoint(  # the tip just inside the rim: grain falling from higher bounces out
                _tip_at(_at("cup_rim", (0.005, 0, -0.005)), POUR),
                1.0,
                rot=rot(POUR),
                speed_scale=0.5,
                dwell=1.2,
            ),
            Waypoint(  # back up over the cup; another spoonful if it sees too little in it
                _tip_at(_at("cup_rim", (-0.03, 0, 0.06)), CARRY),
                1.0,
                rot=rot(CARRY),
                dwell=SETTLE + 0.2,
                retry=Retry(missed=short, back_off=lift, resume=3, cause="too_little_delivered"),
            ),
        ]
        at_lug = _at("bowl_lug")
        left = [
            Waypoint(_at("bowl_lug", (0, 0.045, 0.045)), 0.0, rot=LUG_PINCH),
            Waypoint(at_lug, 0.0, rot=LUG_PINCH, speed_scale=0.5, dwell=0.2),
            Waypoint(at_lug, 1.0, rot=LUG_PINCH, track=False, dwell=SQUEEZE),
            Waypoint(at_lug, 1.0, rot=LUG_PINCH, track=False, after=("right", 8), dwell=0.1),
            Waypoint(at_lug, 0.0, rot=LUG_PINCH, track=False, dwell=0.5),
            Waypoint(_at("left_tcp", (0.0, 0.04, 0.04)), 0.0, rot=LUG_PINCH, track=False),
        ]
        return {"left": left, "right": right}

    # --- verdicts ---------------------------------------------------------------------
    def evaluate(self, model, data) -> TaskState:
        """Success: at least ``granule.delivered`` grains in the cup for 0.5 s. Failures:
        the bowl or cup tipped or shoved 3 cm; more than 15% of the grain on the table;
        the spoon turned over, turned 0.5 rad in the grasp, or dropped once lifted."""
        for name, body in (("bowl", self._bowl), ("cup", self._cup)):
            if tilt(data, body) > 0.4:
                return TaskState(False, f"{name}_tipped")
            if np.linalg.norm(data.xpos[body][:2] - self._start[name][:2]) > KNOCKED:
                return TaskState(False, f"{name}_knocked")
        where = self._where(data)
        if where["table"].mean() > SPILL_SHARE:
            return TaskState(False, "grain_spilled")
        spoon_z = data.xpos[self._spoon][2] - self.scene.table_height
        if spoon_z > 0.04:
            self._lifted = True
        if not self._lifted:
            if tilt(data, self._spoon) > 1.0:
                return TaskState(False, "spoon_flipped")
        else:
            held = self._spoon in held_bodies(model, data, self._right_hand)
            if not held and spoon_z < 0.015:
                return TaskState(False, "spoon_dropped")
            # The spoon's axis against the gripper's: they were one when it closed.
            spoon_x = data.xmat[self._spoon].reshape(3, 3)[:, 0]
            tool_x = data.xmat[self._gripper].reshape(3, 3)[:, 0]
            if held and float(np.arccos(np.clip(spoon_x @ tool_x, -1, 1))) > 0.5:
                return TaskState(False, "spoon_turned_in_grasp")
        if where["cup"].sum() < self.granule.delivered:
            self._delivered_since = None
            return TaskState(False, None)
        if self._delivered_since is None:
            self._delivered_since = float(data.time)
        return TaskState(bool(data.time - self._delivered_since >= SETTLE), None)


class SoybeanScoop(GranularScoop):
    """Soybeans: 40 spheres 7.5 mm across, 0.2 g (dry soybeans are 6-8 mm and
    0.15-0.25 g), friction 0.35 (an assumption for dry beans on glaze, steel and each
    other) and a little rolling resistance (1e-4 m: round, smooth beans roll). Four in
    the cup (0.8 g, a tenth of the 8 g in the dish) is a success; the operator wants to
    see five in the spoon. What this misses: a real dish holds hundreds of beans in a
    deep pile; 40 lie one layer deep, so a scoop is a push that heaps them, not a dig."""

    name = "soybean_scoop"
    description = "right scoops soybeans from a dish the left holds, tips them into a cup"
    granule = Granule("soybean", 0.00375, 0.0, 0.0002, 0.35, 0.0001, 40, 4)
