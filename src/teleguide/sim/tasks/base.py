"""What a task is: objects, a seeded initial state, an operator script, and predicates.

Outcomes come from the physics only: a task never draws its result at random. Its
``randomize`` sets where things start; the operators and MuJoCo decide what happens.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import ArrayLike

from teleguide.data.goal_frames import GoalFrame, goal_frame_features, goal_frame_names
from teleguide.sim.scene import LEFT_BIT, RIGHT_BIT, WORLD_BIT, SceneConfig
from teleguide.sim.script import Waypoint

OBJECT_CONTYPE = WORLD_BIT
OBJECT_CONAFFINITY = WORLD_BIT | LEFT_BIT | RIGHT_BIT

# Tool rotations in an arm's base frame: pointing down, fingers closing along y
# (across the table) or along x (toward the robot).
DOWN_Y = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])
DOWN_X = np.array([[0, 1.0, 0], [1.0, 0, 0], [0, 0, -1.0]])


# Sleeping islands (MuJoCo's): a tree slower than this (MuJoCo's velocity measure) for a
# while is frozen until something awake touches it. Particles nothing touches (a heap of
# grain or water standing in its vessel, water spilled on the table) cost nothing then;
# whatever is in a held vessel or a held spoon is in the arm's island, which never
# sleeps, so what is being handled stays awake.
SLEEP_TOLERANCE = 0.01


def sleeping(spec: mujoco.MjSpec) -> None:
    """Let resting islands sleep (see :data:`SLEEP_TOLERANCE`)."""
    spec.option.enableflags |= mujoco.mjtEnableBit.mjENBL_SLEEP
    spec.option.sleep_tolerance = SLEEP_TOLERANCE


@dataclass(frozen=True)
class TaskState:
    """What the monitor needs each check: task-specific verdicts of this instant."""

    success: bool
    failure: str | None  # cause of an irreversible task failure, or None


class Task(ABC):
    """A bimanual task. Subclasses set ``name`` and ``description``."""

    name: str = ""
    description: str = ""
    time_limit: float = 30.0  # s, as the paper's data episodes
    # The paper's Table I group: 1 basic (single-stage) or 2 interactive fine-grained
    # (multi-step, inter-object, small objects); None for a task the paper does not have.
    group: int | None = None
    # Bodies that must stay on the table (dropped or knocked off is a failure).
    tracked_bodies: tuple[str, ...] = ()
    # Sites that mark a randomised goal (where to set something down): the camera sees
    # them, so the learner must too, or it cannot tell a placement on target from one off.
    goal_sites: tuple[str, ...] = ()
    # Parts read in their goal's frame as well (teleguide.data.goal_frames): the offset
    # a value must see to point at this episode's goal rather than where goals usually are.
    goal_frames: tuple[GoalFrame, ...] = ()
    # m, world x and y: the goal placed this far from where the task's own randomisation
    # puts it. Zero in every collection and evaluation; the diagnostics' shifted-goal split
    # (teleguide.diagnostics.agreement) moves it beyond the training range, to tell a
    # value that reads the goal from one that learned where goals usually are.
    goal_shift: tuple[float, float] = (0.0, 0.0)

    def __init__(self, scene: SceneConfig = SceneConfig()) -> None:
        self.scene = scene

    @abstractmethod
    def add_objects(self, spec: mujoco.MjSpec, scene: SceneConfig) -> None:
        """Add the task's bodies to the follower scene before it compiles."""

    @abstractmethod
    def randomize(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator):
        """Set the seeded initial state of the objects (arms start at home)."""

    @abstractmethod
    def script(self) -> dict[str, list[Waypoint]]:
        """The operator's plan per side: tool waypoints relative to perceived objects."""

    @abstractmethod
    def objects(self, model: mujoco.MjModel, data: mujoco.MjData) -> dict[str, np.ndarray]:
        """World positions of what an operator looks at (object keypoints)."""

    @abstractmethod
    def evaluate(self, model: mujoco.MjModel, data: mujoco.MjData) -> TaskState:
        """Success, and task-specific irreversible failures, at this instant."""

    def features(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        """Object features for the observation: position and orientation of each body,
        the position of each goal site, then each goal frame's part pose."""
        parts = []
        for name in self.tracked_bodies:
            body = model.body(name)
            parts.append(data.xpos[body.id])
            parts.append(data.xquat[body.id])
        parts += [data.site(name).xpos for name in self.goal_sites]
        world = np.concatenate(parts) if parts else np.zeros(0)
        if not self.goal_frames:
            return world
        relative = goal_frame_features(world, self._world_names(), self.goal_frames)
        return np.concatenate([world, relative])

    def _world_names(self) -> list[str]:
        names = []
        for body in self.tracked_bodies:
            names += [f"{body}.{a}" for a in ("x", "y", "z")]
            names += [f"{body}.q{a}" for a in ("w", "x", "y", "z")]
        for site in self.goal_sites:
            names += [f"{site}.{a}" for a in ("x", "y", "z")]
        return names

    def feature_names(self) -> list[str]:
        """Names of :meth:`features` entries."""
        world = self._world_names()
        return world + goal_frame_names(self.goal_frames, world)


def add_box(
    body: mujoco.MjsBody,
    name: str,
    pos,
    size,
    mass: float,
    rgba,
    friction: float = 0.6,
    quat=(1.0, 0.0, 0.0, 0.0),
) -> None:
    """A box geom of a task object (collides with the table, the objects and both arms)."""
    body.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        pos=list(pos),
        quat=list(quat),
        size=list(size),
        mass=mass,
        rgba=list(rgba),
        friction=[friction, 0.01, 0.001],
        contype=OBJECT_CONTYPE,
        conaffinity=OBJECT_CONAFFINITY,
        condim=4,
    )


def add_part(
    body: mujoco.MjsBody,
    name: str,
    kind: mujoco.mjtGeom,
    pos,
    size,
    mass: float,
    rgba,
    friction: float,
    spin: float = 0.01,
    roll: float = 0.001,
    **extra,
) -> None:
    """A collision geom of a task object's part (collides with the table, the objects
    and both arms), condim 3 unless ``extra`` says otherwise: ceramic or steel resting on
    several contact points needs no torsional friction, and each dimension costs solver
    rows. ``spin`` and ``roll`` (m) act only where ``extra`` raises condim."""
    options = {
        "contype": OBJECT_CONTYPE,
        "conaffinity": OBJECT_CONAFFINITY,
        "condim": 3,
        "quat": [1.0, 0, 0, 0],
        **extra,
    }
    body.add_geom(
        name=name,
        type=kind,
        pos=list(pos),
        size=list(size),
        mass=mass,
        rgba=rgba,
        friction=[friction, spin, roll],
        **options,
    )


def gripper_mask(
    model: mujoco.MjModel, sides: tuple[str, ...] = ("left", "right"), palm: bool = True
) -> np.ndarray:
    """A mask over bodies: the fingers of the grippers on ``sides`` and, with ``palm``,
    the gripper bodies they hang from (what a hand holds an object with)."""
    parts = ("finger", "gripper") if palm else ("finger",)
    names = tuple(f"{side}_{part}" for side in sides for part in parts)
    return np.array([model.body(i).name.startswith(names) for i in range(model.nbody)])


def held_bodies(model: mujoco.MjModel, data: mujoco.MjData, hand: np.ndarray) -> set[int]:
    """Bodies in contact with the bodies of ``hand`` (a mask over bodies) now."""
    n = data.ncon
    if n == 0:
        return set()
    bodies = model.geom_bodyid[data.contact.geom[:n]]  # (n, 2)
    touch = hand[bodies]
    return set(bodies[touch[:, 1], 0].tolist()) | set(bodies[touch[:, 0], 1].tolist())


def add_target(spec: mujoco.MjSpec, name: str, pos, radius: float) -> None:
    """A flat disc marking where something must be set down (visual only)."""
    spec.worldbody.add_site(
        name=name,
        pos=list(pos),
        size=[radius, 0.0005, 0],
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        rgba=[0.2, 0.7, 0.3, 0.5],
    )


def site_positions(data: mujoco.MjData, names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """World positions of named sites, copied."""
    return {name: data.site(name).xpos.copy() for name in names}


def carry(goal: str, held: str, hand: str, lift: float = 0.0):
    """Waypoint target that brings the held keypoint to ``goal`` (plus ``lift`` up),
    with the hand keeping the offset at which it holds the object, as seen."""
    up = np.array([0.0, 0.0, lift])

    def target(seen: dict[str, np.ndarray]) -> np.ndarray:
        return seen[goal] + (seen[hand] - seen[held]) + up

    return target


def set_free_pose(
    model: mujoco.MjModel, data: mujoco.MjData, body: str, pos: ArrayLike, yaw: float = 0.0
) -> None:
    """Place a free-floating body at ``pos`` with a yaw about z, at rest."""
    jnt = model.body(body).jntadr[0]
    adr, dadr = model.jnt_qposadr[jnt], model.jnt_dofadr[jnt]
    data.qpos[adr : adr + 3] = pos
    data.qpos[adr + 3 : adr + 7] = [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]
    data.qvel[dadr : dadr + 6] = 0.0


def tilt(data: mujoco.MjData, body_id: int) -> float:
    """Angle (rad) between a body's z axis and the world vertical."""
    return float(np.arccos(np.clip(data.xmat[body_id][8], -1.0, 1.0)))
