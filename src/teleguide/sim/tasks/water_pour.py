"""Water pouring: the right hand lifts a glass holding 100 ml of water and pours it into
a slim glass that the left hand holds still on the table.

Why two hands: the pour is made with the source's lip about a centimetre over the
target's rim (a longer fall scatters the stream), so the source's glass works close to
the target's; a slim 10 cm glass of 180 g goes over to a sideways push of 0.5 N at its
rim. People steady the glass they pour into: the left pinches it by its side, from the
side away from the pour, until the pour is over.

The glasses and the water (assumptions where no source is named):

- Source: a 200 ml glass tumbler, 8 cm across and 6.5 cm high (4 mm walls, 5 mm floor:
  244 ml brimful, 200 ml 1 cm under the rim), 200 g (tumblers of this size are sold at
  150-250 g; 82 cm^3 of 2.5 g/cm^3 glass). The pads grip it 6 cm up (the arm's wrist,
  4.5 cm round the tool axis, then clears the table by 1.5 cm): 80 mm across in a
  gripper that opens 85 mm, so fingers misjudged by more than 2.5 mm across it meet the
  glass as they come in and push it aside.
- Target: a slim glass 5.5 cm across and 10 cm high (165 ml brimful), 180 g.
- Water: 100 ml as 30 particles of 3.33 ml and 3.33 g each, spheres of 7.3 mm radius
  (settled in the source they stand as deep as 104 ml would); see
  :mod:`teleguide.sim.tasks.water` for what they model and what they do not.
- Sleep: MuJoCo's island sleeping is on in this task's world (tolerance 0.01, as the
  scoops'), so water at rest that nothing touches costs nothing.
- Walls: twelve 4 mm boxes per glass, which the water meets, under one smooth cylinder
  skin that the arms meet (fewer contacts; a collision bit reserved in ``sim/scene``).
- Friction: glass on the (wooden or laminate) table 0.4, by the floor disc's contact
  priority (glass on wood runs 0.2-0.5 in handbook tables); glass on the arms' metal
  0.4; the rubber pads keep their own 1.2 (dry glass).

Measured in particles: success is 24 or more (80 ml) in the target and at most 3
(10 ml) spilled (outside both glasses and down on the table or the floor), the target
upright, and every particle in a glass or landed (none still on its way), for 0.5 s.

The pour: the wrist pitches about the pads' closing axis, the rim towards the target;
to 70 degrees in one move with the lip brought over the target, then 5 degrees at a
time through 80-100 (where these particles leave: a sphere must rise a radius over the
lip before it rolls out, so they hold on longer than water, then go together) and 10
degrees at a time to 130, slowly, as a person tips a glass a little more each time the
stream thins. The lip is aimed 8 mm over the rim, just inside the near wall: the stream
leaves it moving on, and lands mid-glass.

What goes wrong, from physics and the operator only: a lip misjudged across the pour
puts the stream on the target's rim and the left's fingers, which scatter it beside
the glass; a pour tipped on briskly throws the last of the water past the far rim; a
pinch on the target misjudged low presses it into the table until the arm's collision
detection stops it; fingers misjudged across the source push it as they come in.
"""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np

from teleguide.sim.scene import SceneConfig
from teleguide.sim.script import Retry, Waypoint
from teleguide.sim.tasks.base import (
    Task,
    TaskState,
    gripper_mask,
    held_bodies,
    set_free_pose,
    site_positions,
    sleeping,
    tilt,
)
from teleguide.sim.tasks.water import CupShape, add_cup, add_particles, settled_heap

Target = Callable[[dict[str, np.ndarray]], np.ndarray]
SOURCE = CupShape(radius=0.040, height=0.065, wall=0.004, floor=0.005, mass=0.20)
TARGET = CupShape(radius=0.0275, height=0.10, wall=0.004, floor=0.005, mass=0.18)
N_DROPS = 30
DROP_R = 0.0073
DROP_MASS = 0.100 / N_DROPS  # kg: 100 g of water
GLASS, GLASS_ON_TABLE = 0.4, 0.4
# Shares of the particles: at least 80 ml of 100 in the target, at most 10 ml spilled.
IN_TARGET_MIN = 0.8
SPILLED_MAX = 0.1
SPILL_Z = 0.03  # m over the table: a particle outside both glasses this low has landed
# Where the glasses stand (nominal centres): side by side across the table, the source
# towards the right arm, 15 cm apart (8 cm of table between them).
SOURCE_XY = np.array([0.42, -0.09])
TARGET_XY = np.array([0.42, 0.06])
# The pads pinch the glasses this high: the wrist (4.5 cm round the tool axis) and the
# gripper's 7 cm body clear the table by 1.5-2 cm.
GRIP_Z = 0.060
TARGET_GRIP_Z = 0.065
# Tool rotations in an arm's base frame. Right: pointing along +y (towards the left arm),
# fingers closing along x. Left: pointing along -y, fingers closing along x.
SIDE_Y = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
SIDE_MINUS_Y = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])
# The pour: the wrist pitches forward about the pads' closing axis (x), the rim towards
# +y, over the target (see the module's docstring). Ten degrees at a time through the
# range where the water leaves threw it in one flood past the far rim (4 of 10 experts
# spilled); five at a time lets it out in a few smaller slides (0 of 10).
TIP = np.radians(70)
TILTS = tuple(np.radians(a) for a in (80, 85, 90, 95, 100, 110, 120, 130))
TIP_PACE = 0.15  # speed_scale of the pour steps: 5-10 degrees in about 0.3-0.9 s
# m from the target's rim up to the source's lip while pouring: as close as a careful
# person pours (a longer fall throws the stream about; 12 mm let 20% of novices fail,
# against 25-75% wanted, with the same causes).
LIP_GAP = 0.008
# The lip this far short of the target's centre (towards the source), just inside its
# near wall (1.5 mm), as people pour over the near rim: the stream leaves it moving on
# and lands 2-4 cm further (aimed at the centre, experts threw it over the far rim).
AIM_BACK = 0.022
SQUEEZE = 0.8  # s to wait, still, for the fingers to close (see bowl_open)
UP = np.array([0.0, 0.0, 1.0])


def pour_rotation(angle: float) -> np.ndarray:
    """World rotation that tilts an upright glass's rim towards +y by ``angle``."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0, 0], [0, c, s], [0, -s, c]])


def _at(name: str, offset=(0.0, 0.0, 0.0)) -> Target:
    shift = np.array(offset)
    return lambda seen: seen[name] + shift


def _pour_at(angle: float, before: float) -> Target:
    """Waypoint target for a pour step: the hand where the source, turned from its tilt
    ``before`` to ``angle``, has its lip ``LIP_GAP`` over the target's centre. The lip is
    the lowest point of the rim; the offset from the hand to the mouth is taken as seen
    now and turned with the glass."""
    turn = pour_rotation(angle) @ pour_rotation(before).T
    rim_down = pour_rotation(angle) @ np.array([0.0, 1.0, 0.0])  # mouth centre to lip

    def target(seen: dict[str, np.ndarray]) -> np.ndarray:
        mouth_from_hand = turn @ (seen["source_mouth"] - seen["right_tcp"])
        lip = seen["target_mouth"] + np.array([0.0, -AIM_BACK, LIP_GAP])
        return lip - SOURCE.inner_radius * rim_down - mouth_from_hand

    return target


class WaterPour(Task):
    """Pour 100 ml from one glass into another held still.

    Recoverable: a grasp that visibly left the source on the table as the hand rose (it
    opens, backs off, looks again and grasps again). Irreversible: water spilled beyond
    10 ml, the source knocked over on the table or lost from the hand, the target tipped,
    either glass off the table; an e-stop.
    """

    name = "water_pour"
    group = 1
    description = "right pours 100 ml (30 particles) from a glass into one the left holds"
    tracked_bodies = ("source", "target")
    # Two grasps, a carry and a pour in eleven steps take an expert 10-13 s and a novice
    # 15-25 s (a slower hand, and the careful steps slower still); a re-grasp adds 5-8 s,
    # which 30 s would cut off before physics decided anything.
    time_limit = 40.0

    def add_objects(self, spec: mujoco.MjSpec, scene: SceneConfig) -> None:
        """Two hollow glasses, grip sites, and the water (in the source once placed)."""
        # Water standing in a glass nobody holds, or spilled and come to rest, sleeps: the
        # pour collects 1.04-1.26 times as fast with this, run by run (docs/tasks.md).
        sleeping(spec)
        h = scene.table_height
        clear = [0.85, 0.9, 0.92, 0.6]
        source = add_cup(spec, "source", [*SOURCE_XY, h], SOURCE, GLASS, GLASS_ON_TABLE, clear)
        source.add_site(name="source_grip", pos=[0, 0, GRIP_Z])
        target = add_cup(spec, "target", [*TARGET_XY, h], TARGET, GLASS, GLASS_ON_TABLE, clear)
        target.add_site(name="target_grip", pos=[0, 0, TARGET_GRIP_Z])
        # The water where it stands at rest in the source at its nominal place: slide
        # joints measure from there, so the home keyframe has it settled, not heaped up.
        heap = settled_heap(SOURCE, N_DROPS, DROP_R, DROP_MASS)
        add_particles(spec, heap + np.array([*SOURCE_XY, h]), DROP_R, DROP_MASS)

    def randomize(self, model, data, rng) -> None:
        """Each glass within +-2 cm of its place, turned about its axis (the skin the pads
        meet is round, so a turn changes only where the water's wall boxes stand), the
        water settled in the source (the same heap, turned and moved with it)."""
        z = self.scene.table_height + 0.0005
        source_xy = SOURCE_XY + rng.uniform(-0.02, 0.02, 2)
        target_xy = TARGET_XY + rng.uniform(-0.02, 0.02, 2)
        yaw = rng.uniform(-0.1, 0.1)
        set_free_pose(model, data, "source", [*source_xy, z], yaw)
        set_free_pose(model, data, "target", [*target_xy, z], rng.uniform(-np.pi, np.pi))
        heap = settled_heap(SOURCE, N_DROPS, DROP_R, DROP_MASS)
        c, s = np.cos(yaw), np.sin(yaw)
        turned = heap @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1.0]])
        base = np.array([*source_xy, z])
        self._drop_ids = np.array([model.body(f"drop{k}").id for k in range(N_DROPS)])
        for k in range(N_DROPS):
            jnt = model.body(f"drop{k}").jntadr[0]
            adr, dadr = model.jnt_qposadr[jnt], model.jnt_dofadr[jnt]
            # Slide joints measure from the body's spec position.
            data.qpos[adr : adr + 3] = base + turned[k] - model.body_pos[self._drop_ids[k]]
            data.qvel[dadr : dadr + 3] = 0.0
        self._source = model.body("source").id
        self._target = model.body("target").id
        self._fingers = gripper_mask(model)
        self._lifted = False
        self._since: float | None = None

    def objects(self, model, data) -> dict[str, np.ndarray]:
        """Grip points and mouth centres of both glasses."""
        return site_positions(data, ("source_grip", "source_mouth", "target_grip", "target_mouth"))

    def script(self) -> dict[str, list[Waypoint]]:
        """Left: beside the target, in, pinch, and hold until the pour is over. Right:
        behind the source, in, pinch, lift 13 cm; once the target is held, carry the
        source up short of it, tip it to 70 degrees bringing the lip over the target's
        near rim, then on in 5- and 10-degree steps to 130, each re-aimed at the rim as
        seen, and hold while it drains (the episode ends when the water has settled)."""
        table_z = self.scene.table_height
        at_grip = _at("source_grip")

        def on_table(seen: dict[str, np.ndarray]) -> bool:
            """The source visibly stayed down as the hand rose."""
            return bool(seen["source_mouth"][2] < table_z + SOURCE.height + 0.04)

        def beside(seen: dict[str, np.ndarray]) -> np.ndarray:
            # Upright, its floor 3 cm over the target's rim, 10 cm short of it: the first
            # tilt step then brings the lip down over the target as the wrist turns. The
            # operator times a step by the hand's travel, not its turn: 7-8 cm of travel
            # make 70 degrees take about a second, not a flick.
            mouth = seen["target_mouth"] + np.array([0.0, -0.10, SOURCE.height + 0.03])
            return mouth + (seen["right_tcp"] - seen["source_mouth"])

        right = [
            Waypoint(_at("source_grip", (0, -0.10, 0)), 0.0, rot=SIDE_Y),
            Waypoint(at_grip, 0.0, rot=SIDE_Y, speed_scale=0.5, dwell=0.2),
            Waypoint(at_grip, 1.0, rot=SIDE_Y, track=False, dwell=SQUEEZE),
            Waypoint(
                lambda s: s["right_tcp"] + 0.13 * UP,  # its floor clears the target's rim
                1.0,
                rot=SIDE_Y,
                speed_scale=0.6,
                track=False,
                retry=Retry(
                    missed=on_table,
                    back_off=Waypoint(
                        lambda s: s["right_tcp"] + np.array([0, -0.08, 0.0]),
                        0.0,
                        rot=SIDE_Y,
                        track=False,
                    ),
                    resume=0,
                    cause="source_not_grasped",
                ),
            ),
            Waypoint(beside, 1.0, rot=SIDE_Y, after=("left", 2), dwell=0.3),
        ]
        before = 0.0
        for k, angle in enumerate((TIP, *TILTS)):
            right.append(
                Waypoint(
                    _pour_at(angle, before),
                    1.0,
                    rot=pour_rotation(angle) @ SIDE_Y,
                    speed_scale=0.4 if k == 0 else TIP_PACE,
                    track=False,
                    dwell=1.0 if angle == TILTS[-1] else 0.2,  # the last: let it drain
                )
            )
            before = angle
        at_target = _at("target_grip")
        left = [
            Waypoint(_at("target_grip", (0, 0.10, 0)), 0.0, rot=SIDE_MINUS_Y),
            Waypoint(at_target, 0.0, rot=SIDE_MINUS_Y, speed_scale=0.5, dwell=0.2),
            Waypoint(at_target, 1.0, rot=SIDE_MINUS_Y, track=False, dwell=SQUEEZE),
            Waypoint(
                at_target,
                1.0,
                rot=SIDE_MINUS_Y,
                track=False,
                after=("right", len(right) - 1),
                dwell=0.5,
            ),
        ]
        return {"left": left, "right": right}

    def water(self, model, data) -> dict[str, float]:
        """Shares of the water in the source, in the target, and spilled."""
        drops = data.xpos[self._drop_ids]
        in_source = _inside(data, self._source, SOURCE, drops)
        in_target = _inside(data, self._target, TARGET, drops)
        low = drops[:, 2] < self.scene.table_height + SPILL_Z
        spilled = low & ~in_source & ~in_target
        n = float(N_DROPS)
        return {
            "in_source": in_source.sum() / n,
            "in_target": in_target.sum() / n,
            "spilled": spilled.sum() / n,
        }

    def features(self, model, data) -> np.ndarray:
        """Both glasses' poses, then the water's shares and its centroid."""
        shares = self.water(model, data)
        centroid = data.xpos[self._drop_ids].mean(axis=0)
        return np.concatenate([super().features(model, data), list(shares.values()), centroid])

    def feature_names(self) -> list[str]:
        shares = [f"water.{k}" for k in ("in_source", "in_target", "spilled")]
        return super().feature_names() + shares + [f"water.{a}" for a in "xyz"]

    def evaluate(self, model, data) -> TaskState:
        """Success: the shares above, nothing still in the air, the target upright, for
        0.5 s (the source may still be tipped over it: the script does not tilt it back).
        Failures, physical cause first: the target tipped; the source knocked over on the
        table, or lost from the hand; then water spilled beyond the share."""
        if tilt(data, self._target) > 0.6:
            return TaskState(False, "target_tipped")
        source_tilt = tilt(data, self._source)
        held = self._source in held_bodies(model, data, self._fingers)
        z = data.xpos[self._source][2] - self.scene.table_height
        if z > 0.04:
            self._lifted = True
        if not held and source_tilt > 0.6:
            return TaskState(False, "source_dropped" if self._lifted else "source_knocked_over")
        shares = self.water(model, data)
        if shares["spilled"] > SPILLED_MAX:
            return TaskState(False, "water_spilled")
        # The pour is over when no water is still on its way: every particle is in one
        # of the glasses or has landed.
        settled = shares["in_source"] + shares["in_target"] + shares["spilled"] > 0.999
        done = shares["in_target"] >= IN_TARGET_MIN and settled and tilt(data, self._target) < 0.3
        if not done:
            self._since = None
            return TaskState(False, None)
        if self._since is None:
            self._since = float(data.time)
        return TaskState(bool(data.time - self._since >= 0.5), None)


def _inside(data: mujoco.MjData, body: int, shape: CupShape, points: np.ndarray) -> np.ndarray:
    """Which points lie inside a glass: within its inner radius, above its floor, below
    its rim (a heap standing a particle over the rim counts as in)."""
    local = (points - data.xpos[body]) @ data.xmat[body].reshape(3, 3)
    radial = np.hypot(local[:, 0], local[:, 1])
    return (
        (radial < shape.inner_radius)
        & (local[:, 2] > shape.floor)
        & (local[:, 2] < shape.height + DROP_R)
    )
