"""Water as particles, and hollow cups to hold it: helpers of the pouring task.

MuJoCo has no fluid. Water here is a few dozen small spheres that translate but do not
turn (three slide joints each: with no friction between them a spin could never be
started or felt, and three degrees of freedom cost half of six). Against each other,
the cups and the arms they are frictionless, condim 1, a single normal row per contact:
the cheapest contact MuJoCo has, and what makes a heap of them run out of a tilted cup
and level off in the cup it lands in. What they do not model: surface tension (a real
stream holds together and clings to the lip), sloshing waves, splashing droplets, and a
level surface finer than one particle (a sphere must rise a radius over the lip before
it rolls out, so a few dozen of them stay in longer than water and then leave in a few
slides rather than a steady stream).

On the table and the floor they meet sliding friction through explicit contact pairs
(water that lands on a table stays as a puddle; a frictionless sphere would slide away
for ever), and those pairs replace the default contacts with the world.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import mujoco
import numpy as np

from teleguide.sim.scene import LEFT_BIT, RIGHT_BIT, WATER_BIT, WORLD_BIT

WATER_RGBA = [0.35, 0.6, 0.95, 0.8]
# Higher than any object geom's, so that a particle's condim 1 (no friction) wins every
# contact it has: MuJoCo otherwise takes the larger condim and friction of the two.
PARTICLE_PRIORITY = 2
PUDDLE_FRICTION = 0.8  # a wet sphere on the table: stops where it lands (assumed)
# Who meets whom (contype, conaffinity). Particles meet each other, the glasses' walls
# and floors, and the arms (not the table: explicit pairs do that). Walls meet particles
# and the other glass's walls, not the arms: the arms meet a glass by its skin, one
# smooth cylinder over the wall boxes, which nothing else meets. Pads on twelve wall
# boxes made 20-30 contacts (80-120 solver rows) per grasp; on the skin, a few. Floors
# meet the table, the arms and the particles.
PARTICLE_BITS = (WATER_BIT, WATER_BIT | LEFT_BIT | RIGHT_BIT)
WALL_BITS = (WATER_BIT, WATER_BIT)
SKIN_BITS = (0, LEFT_BIT | RIGHT_BIT)
FLOOR_BITS = (WORLD_BIT | WATER_BIT, WORLD_BIT | LEFT_BIT | RIGHT_BIT | WATER_BIT)


@dataclass(frozen=True)
class CupShape:
    """A hollow cylindrical cup: a floor disc and ``segments`` wall boxes (m, kg)."""

    radius: float  # outer radius (apothem of the polygon: the width across flats)
    height: float  # table to rim
    wall: float  # wall thickness
    floor: float  # floor thickness
    mass: float
    segments: int = 12

    def __post_init__(self) -> None:
        if min(self.radius, self.height, self.wall, self.floor, self.mass) <= 0:
            raise ValueError(f"a cup's sizes and mass must be positive: {self}")
        if self.wall >= self.radius or self.floor >= self.height:
            raise ValueError(f"a cup's wall and floor must leave room inside: {self}")
        if self.segments < 6:
            raise ValueError(f"a cup's wall needs 6 or more segments: {self}")

    @property
    def inner_radius(self) -> float:
        return self.radius - self.wall

    @property
    def capacity(self) -> float:
        """Brimful volume, m^3."""
        return float(np.pi * self.inner_radius**2 * (self.height - self.floor))


def add_cup(
    spec: mujoco.MjSpec,
    name: str,
    pos,
    shape: CupShape,
    friction: float,
    table_friction: float,
    rgba,
    free: bool = True,
) -> mujoco.MjsBody:
    """A cup body (free unless ``free`` is False): a floor disc (priority 1: its friction
    on the table is its own, not the table's larger 0.8), wall boxes for the water and a
    skin for the arms (see the bits above). Mass spread over floor and walls by volume."""
    body = spec.worldbody.add_body(name=name, pos=list(pos))
    if free:
        body.add_freejoint()
    n = shape.segments
    side = shape.radius * np.tan(np.pi / n)  # half length of a polygon side
    wall_h = shape.height - shape.floor
    floor_vol = np.pi * shape.radius**2 * shape.floor
    wall_vol = n * 2 * side * shape.wall * wall_h
    density = shape.mass / (floor_vol + wall_vol)
    common = dict(
        condim=3,
        rgba=rgba,
        # Glass barely gives: its stiff contacts dominate the mix (solmix), so that pads
        # squeezing a 4 mm wall sink in a fraction of a millimetre, not through it (the
        # default time constant, 0.02 s, lets light pads pass through at 70 N).
        solref=[0.008, 1.0],
        solmix=100.0,
    )
    body.add_geom(
        name=f"{name}_floor",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        pos=[0, 0, shape.floor / 2],
        size=[shape.radius, shape.floor / 2, 0],
        mass=density * floor_vol,
        friction=[table_friction, 0.01, 0.001],
        priority=1,
        contype=FLOOR_BITS[0],
        conaffinity=FLOOR_BITS[1],
        **common,
    )
    r = shape.radius - shape.wall / 2
    for i in range(n):
        yaw = 2 * np.pi * i / n
        body.add_geom(
            name=f"{name}_wall{i}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=[r * np.cos(yaw), r * np.sin(yaw), shape.floor + wall_h / 2],
            quat=[np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)],
            # The boxes overlap a little at the corners: no gap for a particle to find.
            size=[shape.wall / 2, side * 1.05, wall_h / 2],
            mass=density * wall_vol / n,
            friction=[friction, 0.01, 0.001],
            contype=WALL_BITS[0],
            conaffinity=WALL_BITS[1],
            **common,
        )
    body.add_geom(  # the skin the arms feel: massless, invisible, a true cylinder
        name=f"{name}_skin",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        pos=[0, 0, shape.floor + wall_h / 2],
        size=[shape.radius, wall_h / 2, 0],
        mass=0.0,
        friction=[friction, 0.01, 0.001],
        contype=SKIN_BITS[0],
        conaffinity=SKIN_BITS[1],
        **{**common, "rgba": [0, 0, 0, 0]},
    )
    body.add_site(name=f"{name}_mouth", pos=[0, 0, shape.height])
    return body


def add_particles(
    spec: mujoco.MjSpec, positions: np.ndarray, radius: float, mass: float
) -> list[str]:
    """A frictionless sphere at each of ``positions`` (world, m), each a body on three
    slide joints (x, y, z, measured from there), with friction pairs against the table
    and the floor; returns the body names."""
    names = []
    for k, pos in enumerate(positions):
        name = f"drop{k}"
        body = spec.worldbody.add_body(name=name, pos=list(pos))
        for axis, a in zip("xyz", np.eye(3), strict=True):
            body.add_joint(name=f"{name}_{axis}", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=list(a))
        body.add_geom(
            name=f"{name}_geom",
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[radius, 0, 0],
            mass=mass,
            rgba=WATER_RGBA,
            contype=PARTICLE_BITS[0],
            conaffinity=PARTICLE_BITS[1],
            condim=1,
            priority=PARTICLE_PRIORITY,
            # Water is nearly incompressible: stiff contacts (the shortest time constant
            # stable at the 2 ms step), or a 3 g particle under a heap of others sinks
            # through a 5 mm glass floor (the default 0.02 s lets it sink centimetres).
            solref=[0.004, 1.0],
        )
        spec.add_exclude(bodyname1="world", bodyname2=name)
        for ground in ("table", "floor"):
            spec.add_pair(
                geomname1=f"{name}_geom",
                geomname2=ground,
                condim=3,
                friction=[PUDDLE_FRICTION, PUDDLE_FRICTION, 0.005, 0.0001, 0.0001],
            )
        names.append(name)
    return names


@cache
def settled_heap(shape: CupShape, count: int, radius: float, mass: float) -> np.ndarray:
    """Particle centres (count, 3), relative to the cup's base centre, of water poured
    into a cup standing still and left to settle: a physical rest state, so that an
    episode's water does not move by itself. Computed once per process (deterministic)."""
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.002
    spec.worldbody.add_geom(
        name="table", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1, 1, 0.01], contype=1, conaffinity=1
    )
    spec.worldbody.add_geom(
        name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, pos=[0, 0, -1], size=[1, 1, 0.01]
    )
    add_cup(spec, "cup", [0, 0, 0], shape, 0.4, 0.4, [1, 1, 1, 1], free=False)
    add_particles(spec, np.zeros((count, 3)), radius, mass)
    model = spec.compile()
    data = mujoco.MjData(model)
    # Drop them in from a loose column inside the cup: rings of particles, layer on
    # layer, each layer turned a little, a little jitter to break symmetry.
    rng = np.random.default_rng(0)
    inner = shape.inner_radius - radius
    start = np.zeros((count, 3))
    k, z = 0, shape.floor + radius * 1.1
    while k < count:
        for rho, n_ring in ((0.0, 1), (inner * 0.5, 6), (inner, 12)):
            for j in range(n_ring):
                if k == count:
                    break
                angle = 2 * np.pi * j / n_ring + 0.3 * z / radius
                start[k] = [rho * np.cos(angle), rho * np.sin(angle), z]
                k += 1
        z += 2.05 * radius
    start[:, :2] += rng.uniform(-0.0005, 0.0005, (count, 2))
    data.qpos[:] = start.ravel()  # the particles' slide joints are all there is
    for _ in range(1500):
        mujoco.mj_step(model, data)
    return data.qpos.reshape(count, 3).copy()
