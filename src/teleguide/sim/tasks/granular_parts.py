"""The parts of the scooping tasks: a steel scoop-spoon with a concave bowl, a sloped
ceramic bowl of grain held by a lug, a straight-walled cup, and the grains themselves.

Sizes and masses are in :mod:`teleguide.sim.tasks.granular_scoop`'s docstring; this
module only builds them, and settles a pile of grain in the bowl once per kind of grain.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache, partial
from typing import Any

import mujoco
import numpy as np

from teleguide.sim.tasks.base import OBJECT_CONAFFINITY, OBJECT_CONTYPE, add_part, sleeping

# --- the spoon (spoon frame: origin under the base's centre, x to the tip, z up) ------
BASE = (0.026, 0.018, 0.0005)  # half sizes of the flat 1 mm base: 52 x 36 mm
RIM_T = 0.001  # steel sheet
SIDE_H = 0.008  # side and back rims, above the base
NECK = (0.030, 0.0035, 0.0015)  # half length, width, thickness
HANDLE = (0.0275, 0.006, 0.001)
RIM_Z = 2 * BASE[2] + SIDE_H - NECK[2]  # strip centreline where it leaves the back rim
JOIN = BASE[0] - 0.001  # the strip starts at the back rim
STRIP_LEN = 2 * (NECK[0] + HANDLE[0])
# The strip rises from the back rim, as a spoon's handle does: nose up or down in a
# dish, the handle stays clear of the dish's near side.
RISE = 0.5  # rad
NECK_PINCH = 0.045  # m along the strip from the bowl: 3 cm up, in the neck's far half
# The spoon rest: a ceramic bar across the handle near its end, on a block.
REST_S = 0.100  # m along the strip from the bowl, where the handle lies on the bar
REST_BAR = 0.006  # bar radius
REST_BLOCK = (0.008, 0.020)  # half sizes of its block (x, y)
STEEL = 7900.0  # kg/m^3
SPOON_MASSES = {
    "base": STEEL * 8 * BASE[0] * BASE[1] * BASE[2],
    "side": STEEL * 2 * BASE[0] * RIM_T * SIDE_H,
    "back": STEEL * 2 * BASE[1] * RIM_T * SIDE_H,
    "neck": STEEL * 8 * NECK[0] * NECK[1] * NECK[2],
    "handle": STEEL * 8 * HANDLE[0] * HANDLE[1] * HANDLE[2],
}

# --- the dish of grain: a long flat floor as wide as the spoon, four sloping sides ----
# A loaf-shaped ceramic dish: the grain gathers in the floor's narrow strip, where the
# spoon pushes along it; the ends slope as the sides do.
FLOOR = (0.050, 0.022)  # half length (x, along the scoop), half width of the floor
BOWL_H = 0.040  # rim height above the table
BOWL_WALL = 0.005
BOWL_FLOOR_T = 0.006
PANEL_TILT = 0.7  # rad from vertical: the sides slope out 40 degrees
RIM = tuple(f + (BOWL_H - BOWL_FLOOR_T) * np.tan(PANEL_TILT) for f in FLOOR)  # inner
# The lug, a bar ending in a bead (bowl_open's), pinched from above (at 3 cm a hand
# coming in level, as in bowl_open, would put its wrist on the table): out past the
# rim, so that the pads stay clear of the wall.
LUG = (0.016, 0.006, 0.005)  # bar half sizes: radial, tangential, thickness
BEAD = 0.011
BEAD_R = RIM[1] + 2 * BOWL_WALL + 0.024  # bead centre from the axis
LUG_Z = BOWL_H - 0.012
# Tool centre when pinching the lug, with the tool pointing 45 degrees down towards the
# bowl: the pad tips 15 mm past the bead's centre, on the line through it.
LUG_GRIP_BACK = 0.015 * 0.5**0.5

# --- the cup: straight octagonal walls on a base -------------------------------------
CUP_R = 0.040  # outer apothem: 8 cm across, 7 cm inside
CUP_WALL = 0.005
CUP_H = 0.075
CUP_FLOOR_T = 0.006
CUP_MASS = 0.22  # kg

CERAMIC = 0.4  # glazed ceramic against steel, ceramic or grain (the grain's own is larger)
FOOT_ON_TABLE = 0.5


@dataclass(frozen=True)
class Granule:
    """One kind of grain as simulated. ``half_length`` > 0 makes it a capsule (that
    long a cylinder between its two hemispheres); ``rolling`` is MuJoCo's rolling
    friction length (m), 0 for none; ``delivered`` grains in the cup are a success."""

    name: str
    radius: float  # m
    half_length: float  # m
    mass: float  # kg
    friction: float  # sliding, against itself and the vessels
    rolling: float  # m
    count: int
    delivered: int

    def __post_init__(self) -> None:
        if self.radius <= 0 or self.half_length < 0 or self.mass <= 0:
            raise ValueError(f"{self.name}: radius and mass must be > 0, half_length >= 0")
        if not 0 < self.delivered <= self.count:
            raise ValueError(f"{self.name}: delivered must be in 1..count ({self.count})")

    @property
    def size(self) -> float:
        """Largest extent (m)."""
        return 2 * (self.radius + self.half_length)


# Steel and ceramic parts, with the spoon's torsional and rolling friction (they act only
# where a part raises condim).
_geom = partial(add_part, spin=0.005, roll=0.0001)


def strip_point(s: float) -> tuple[float, float]:
    """(x, z) in the spoon frame of the strip's centreline ``s`` m from the bowl."""
    return -JOIN - s * np.cos(RISE), RIM_Z + s * np.sin(RISE)


def rest_bar_centre() -> tuple[float, float]:
    """(x, z) in the spoon frame of the rest's bar axis: the bar just under the handle,
    so that the spoon lies on its base and the bar."""
    x, z = strip_point(REST_S)
    normal = np.array([np.sin(RISE), np.cos(RISE)])  # the strip's upward normal
    return tuple(np.array([x, z]) - (HANDLE[2] + REST_BAR) * normal)


def add_spoon(spec: mujoco.MjSpec, pos) -> None:
    """The spoon: a flat base with side and back rims (the front edge open, thin as a
    spoon's, to slide under grain), spoon_grasp's neck and handle strip rising from the
    back rim; and the rest its handle lies on (spoon frame at ``pos``)."""
    box = mujoco.mjtGeom.mjGEOM_BOX
    spoon = spec.worldbody.add_body(name="spoon", pos=list(pos))
    spoon.add_freejoint()
    steel = [0.78, 0.8, 0.83, 1]
    # Steel barely gives: its stiffer contacts win the mix (as spoon_grasp's).
    stiff: dict[str, Any] = {"solref": [0.004, 1.0], "solmix": 100.0, "condim": 4}
    bx, by, bt = BASE
    _geom(spoon, "spoon_base", box, [0, 0, bt], BASE, SPOON_MASSES["base"], steel, 0.4, **stiff)
    for j, sign in enumerate((1.0, -1.0)):
        _geom(
            spoon, f"spoon_side{j}", box, [0, sign * (by - RIM_T / 2), 2 * bt + SIDE_H / 2],
            [bx, RIM_T / 2, SIDE_H / 2], SPOON_MASSES["side"] / 2, steel, 0.4, **stiff,
        )  # fmt: skip
    _geom(
        spoon, "spoon_back", box, [-(bx - RIM_T / 2), 0, 2 * bt + SIDE_H / 2],
        [RIM_T / 2, by - RIM_T, SIDE_H / 2], SPOON_MASSES["back"], steel, 0.4, **stiff,
    )  # fmt: skip
    quat = [np.cos(RISE / 2), 0, np.sin(RISE / 2), 0]  # the far end up (towards -x)
    for part, (half_len, half_w, half_t), start in (
        ("neck", NECK, 0.0),
        ("handle", HANDLE, 2 * NECK[0]),
    ):
        x, z = strip_point(start + half_len)
        _geom(
            spoon, f"spoon_{part}", box, [x, 0, z], [half_len, half_w, half_t],
            SPOON_MASSES[part], steel, 0.4, quat=quat, **stiff,
        )  # fmt: skip
    x, z = strip_point(NECK_PINCH)
    spoon.add_site(name="spoon_neck", pos=[x, 0, z])
    spoon.add_site(name="spoon_c", pos=[0, 0, 2 * bt])  # the base's upper face, centre
    spoon.add_site(name="spoon_tip", pos=[bx, 0, 0])  # the front edge, underneath
    bar_x, bar_z = rest_bar_centre()
    rest = spec.worldbody.add_body(name="spoon_rest", pos=[pos[0] + bar_x, pos[1], pos[2]])
    rest.add_freejoint()
    white = [0.92, 0.9, 0.85, 1]
    block_h = (bar_z - REST_BAR) / 2
    _geom(
        rest, "rest_block", box, [0, 0, block_h], [*REST_BLOCK, block_h], 0.12, white,
        FOOT_ON_TABLE, priority=1,
    )  # fmt: skip
    _geom(
        rest, "rest_bar", mujoco.mjtGeom.mjGEOM_CAPSULE, [0, 0, bar_z],
        [REST_BAR, REST_BLOCK[1], 0], 0.01, white, CERAMIC,
        quat=[np.cos(np.pi / 4), np.sin(np.pi / 4), 0, 0],
    )  # fmt: skip


def _octagon_side(apothem: float) -> float:
    return apothem * np.tan(np.pi / 8)


def add_bowl(spec: mujoco.MjSpec, pos) -> None:
    """The dish of grain: a flat floor (its only contact with the table), four panels
    sloping out to the rim, and a lug ending in a bead facing +y (the left arm)."""
    box = mujoco.mjtGeom.mjGEOM_BOX
    bowl = spec.worldbody.add_body(name="bowl", pos=list(pos))
    bowl.add_freejoint()
    white, glaze = [0.92, 0.9, 0.85, 1], [0.55, 0.35, 0.25, 1]
    fx, fy = FLOOR
    _geom(
        bowl, "bowl_floor", box, [0, 0, BOWL_FLOOR_T / 2],
        [fx + BOWL_WALL, fy + BOWL_WALL, BOWL_FLOOR_T / 2], 0.11, white, FOOT_ON_TABLE, priority=1,
    )  # fmt: skip
    rise = BOWL_H - BOWL_FLOOR_T
    slant = rise / np.cos(PANEL_TILT)  # panel length, floor to rim
    out, down = BOWL_WALL / 2 * np.cos(PANEL_TILT), BOWL_WALL / 2 * np.sin(PANEL_TILT)
    mid_z = BOWL_FLOOR_T + rise / 2 - down
    for i, yaw in enumerate((0.0, np.pi / 2, np.pi, 3 * np.pi / 2)):
        floor_r, along = (fx, RIM[1]) if i % 2 == 0 else (fy, RIM[0])
        mid_r = floor_r + rise / 2 * np.tan(PANEL_TILT) + out
        # Turn about z by yaw, then tilt the panel's top outwards (about its local y).
        qz = np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])
        qy = np.array([np.cos(PANEL_TILT / 2), 0, np.sin(PANEL_TILT / 2), 0])
        quat = np.zeros(4)
        mujoco.mju_mulQuat(quat, qz, qy)
        # As long as the rim's side: the overlaps at the corners lie outside the dish.
        _geom(
            bowl, f"bowl_panel{i}", box, [mid_r * np.cos(yaw), mid_r * np.sin(yaw), mid_z],
            [BOWL_WALL / 2, along + BOWL_WALL, slant / 2], 0.035, glaze, CERAMIC,
            quat=list(quat),
        )  # fmt: skip
    lug_r = BEAD_R - LUG[0]
    _geom(bowl, "bowl_lug", box, [0, lug_r, LUG_Z], [LUG[1], LUG[0], LUG[2]], 0.02, glaze, CERAMIC)
    _geom(
        bowl, "bowl_bead", mujoco.mjtGeom.mjGEOM_SPHERE, [0, BEAD_R, LUG_Z], [BEAD, 0, 0],
        0.03, glaze, CERAMIC,
    )  # fmt: skip
    bowl.add_site(name="bowl_lug", pos=[0, BEAD_R + LUG_GRIP_BACK, LUG_Z + LUG_GRIP_BACK])
    bowl.add_site(name="bowl_c", pos=[0, 0, BOWL_FLOOR_T])  # the floor's centre


def add_cup(spec: mujoco.MjSpec, pos) -> None:
    """The cup: a base and eight straight wall boxes (walls 2 mm clear of the table)."""
    box = mujoco.mjtGeom.mjGEOM_BOX
    cup = spec.worldbody.add_body(name="cup", pos=list(pos))
    cup.add_freejoint()
    colour = [0.3, 0.45, 0.7, 1]
    _geom(
        cup, "cup_floor", box, [0, 0, CUP_FLOOR_T / 2],
        [CUP_R - 0.004, CUP_R - 0.004, CUP_FLOOR_T / 2], 0.08, colour, FOOT_ON_TABLE, priority=1,
    )  # fmt: skip
    half_h = (CUP_H - 0.002) / 2
    side = _octagon_side(CUP_R)
    for i in range(8):
        yaw = i * np.pi / 4
        r = CUP_R - CUP_WALL / 2
        _geom(
            cup, f"cup_wall{i}", box, [r * np.cos(yaw), r * np.sin(yaw), 0.002 + half_h],
            [CUP_WALL / 2, side, half_h], (CUP_MASS - 0.08) / 8, colour, CERAMIC,
            quat=[np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)],
        )  # fmt: skip
    cup.add_site(name="cup_c", pos=[0, 0, CUP_FLOOR_T])
    cup.add_site(name="cup_rim", pos=[0, 0, CUP_H])


def add_grains(spec: mujoco.MjSpec, granule: Granule, origin) -> None:
    """``granule.count`` free grains named grain0.., stacked above ``origin``."""
    kind = mujoco.mjtGeom.mjGEOM_CAPSULE if granule.half_length else mujoco.mjtGeom.mjGEOM_SPHERE
    condim = 6 if granule.rolling else 3
    for k in range(granule.count):
        body = spec.worldbody.add_body(
            name=f"grain{k}", pos=[origin[0], origin[1], origin[2] + 0.01 * (k + 1)]
        )
        body.add_freejoint()
        body.add_geom(
            name=f"grain{k}",
            type=kind,
            size=[granule.radius, granule.half_length, 0],
            mass=granule.mass,
            rgba=[0.85, 0.75, 0.45, 1],
            friction=[granule.friction, 0.002, granule.rolling],
            contype=OBJECT_CONTYPE,
            conaffinity=OBJECT_CONAFFINITY,
            condim=condim,
            # Stiff: a grain falling 8 cm into the cup meets its floor at 1.3 m/s, and
            # MuJoCo's default contact (0.02 s) would let it sink through 6 mm of it.
            solref=[0.004, 1.0],
            solmix=100.0,
        )


def scene_options(spec: mujoco.MjSpec) -> None:
    """The follower scene's solver options (scene.build_follower_scene's), and sleep."""
    sleeping(spec)
    spec.option.timestep = 0.002
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10.0
    spec.option.noslip_iterations = 3


@cache
def settled_pile(granule: Granule, seed: int = 0) -> np.ndarray:
    """Poses (count, 7: position, quaternion) of the grains settled in the bowl, in the
    bowl's frame: dropped at random in the bowl on a table of their own and left 2 s
    to come to rest. Computed once per kind of grain; episodes place this pile with
    their bowl, so every episode starts from grain at rest."""
    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    scene_options(spec)
    spec.worldbody.add_geom(
        name="table", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1, 1, 0.01],
        friction=[0.8, 0.01, 0.001],
    )  # fmt: skip
    add_bowl(spec, [0, 0, 0])
    add_grains(spec, granule, [0, 0, 0])
    model = spec.compile()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(seed)
    # Drop positions: a loose lattice over the floor (grains a tenth of their size apart,
    # layer over layer), the grains drawn at random from it.
    gap = 1.1 * granule.size
    nx, ny = (int(2 * f / gap) for f in FLOOR)
    layers = int(np.ceil(granule.count / (nx * ny))) + 1
    lattice = [
        ((i + 0.5) * gap - FLOOR[0], (j + 0.5) * gap - FLOOR[1], BOWL_FLOOR_T + (0.6 + k) * gap)
        for k in range(layers)
        for i in range(nx)
        for j in range(ny)
    ]
    chosen = rng.choice(len(lattice), granule.count, replace=False)
    for k, spot in enumerate(chosen):
        adr = model.jnt_qposadr[model.body(f"grain{k}").jntadr[0]]
        data.qpos[adr : adr + 3] = lattice[spot]
        quat = rng.normal(size=4)
        data.qpos[adr + 3 : adr + 7] = quat / np.linalg.norm(quat)
    while data.time < 2.0:
        mujoco.mj_step(model, data)
    bowl = model.body("bowl").id
    rot = data.xmat[bowl].reshape(3, 3)
    inverse = np.zeros(4)
    mujoco.mju_negQuat(inverse, data.xquat[bowl])
    poses = np.zeros((granule.count, 7))
    for k in range(granule.count):
        b = model.body(f"grain{k}").id
        poses[k, :3] = rot.T @ (data.xpos[b] - data.xpos[bowl])
        mujoco.mju_mulQuat(poses[k, 3:], inverse, data.xquat[b])
    return poses
