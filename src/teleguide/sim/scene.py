"""The two simulated worlds: followers at a table, and leaders on the operator's desk.

Leaders live in a separate model so that they can never touch the scene; the session
loop couples the two worlds only through joint signals, as real hardware does.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from teleguide.arms import SIDES
from teleguide.robot.arm import XARM7_HOME
from teleguide.robot.follower import FollowerConfig, FollowerHandles, add_follower
from teleguide.robot.leader import LeaderConfig, LeaderHandles, add_leader

# Collision bits: objects and the table collide with everything; each arm collides with
# the world and with the other arm, never with itself.
WORLD_BIT, LEFT_BIT, RIGHT_BIT = 1, 2, 4
# Bits 8 and up are the tasks' own, reserved here so that no two tasks share one:
SEAT_BIT = 8  # bowl_open: lid plates on invisible seats at the bowls' rims
# water_pour: water particles and the glasses' walls and floors they meet; the arms meet
# each glass through one smooth outer skin instead of its wall boxes.
WATER_BIT = 16
ARM_BITS = {"left": (LEFT_BIT, WORLD_BIT | RIGHT_BIT), "right": (RIGHT_BIT, WORLD_BIT | LEFT_BIT)}

HOME_Q = XARM7_HOME
# The follower world's cameras: a front and two side views of the table, one per wrist.
CAMERAS = ("front", "left", "right", "left_wrist", "right_wrist")


@dataclass(frozen=True)
class SceneConfig:
    """Layout and physics options of the follower world (m, s)."""

    timestep: float = 0.002  # physics step; one servo tick by default
    table_height: float = 0.75
    table_size: tuple[float, float] = (0.40, 0.60)  # half extents in x and y
    table_center_x: float = 0.45
    base_x: float = 0.0  # arm bases sit on the near edge of the table
    base_y: float = 0.35  # left arm at +y, right arm at -y
    follower: FollowerConfig = FollowerConfig()
    impratio: float = 10.0  # stiffer friction cones keep grasps from creeping
    # Post-solve friction pass: without it soft contacts let a part held off its centre
    # of mass creep round the fingers by a degree a second.
    noslip_iterations: int = 3


@dataclass(frozen=True)
class LeaderSceneConfig:
    """Layout and physics options of the leader world."""

    timestep: float = 0.002
    base_y: float = 0.30
    leader: LeaderConfig = field(default_factory=LeaderConfig)
    # The operator's hand on each handle (kg; each episode sets its operator's), held up
    # by the person (MuJoCo gravcomp), so it adds inertia but no weight to the leader.
    hand_mass: float = 0.21
    hand_grip: tuple[float, float, float] = (0.0, 0.02, 0.01)  # m, in the flange frame


def hand_inertia(mass: float) -> list[float]:
    """Inertia of a hand of ``mass`` kg about its centre: a 4 cm-radius solid sphere."""
    return [0.4 * mass * 0.04**2] * 3


def _look_at(eye: np.ndarray, target: np.ndarray, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Quaternion of a MuJoCo camera (looking along its -z, y up) at ``eye`` facing ``target``."""
    back = eye - target
    back /= np.linalg.norm(back)
    right = np.cross(np.asarray(up, float), back)
    right /= np.linalg.norm(right)
    upv = np.cross(back, right)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.column_stack([right, upv, back]).ravel())
    return quat


@dataclass
class FollowerScene:
    """The follower world as a spec (extendable by tasks) plus the names it holds."""

    spec: mujoco.MjSpec
    arms: dict[str, FollowerHandles]
    config: SceneConfig
    cameras: tuple[str, ...]


def build_follower_scene(
    config: SceneConfig = SceneConfig(),
    add_objects: Callable[[mujoco.MjSpec, SceneConfig], None] | None = None,
) -> FollowerScene:
    """Two xArm 7 followers facing a table, with front, side and wrist cameras.

    ``add_objects`` lets a task add its objects to the spec before compiling.
    """
    spec = mujoco.MjSpec()
    spec.modelname = "teleguide_followers"
    spec.compiler.degree = False  # every angle in this package is in radians
    spec.option.timestep = config.timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = config.impratio
    spec.option.noslip_iterations = config.noslip_iterations
    spec.visual.global_.offwidth = 640
    spec.visual.global_.offheight = 480
    world = spec.worldbody
    world.add_light(pos=[0.4, 0, 2.5], dir=[0, 0, -1], diffuse=[0.8, 0.8, 0.8])
    world.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[3, 3, 0.05],
        rgba=[0.5, 0.5, 0.5, 1],
        contype=WORLD_BIT,
        conaffinity=WORLD_BIT | LEFT_BIT | RIGHT_BIT,
    )
    h = config.table_height
    hx, hy = config.table_size
    world.add_geom(
        name="table",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        pos=[config.table_center_x, 0, h - 0.025],
        size=[hx, hy, 0.025],
        rgba=[0.55, 0.4, 0.3, 1],
        friction=[0.8, 0.01, 0.001],
        contype=WORLD_BIT,
        conaffinity=WORLD_BIT | LEFT_BIT | RIGHT_BIT,
    )
    arms: dict[str, FollowerHandles] = {}
    for side, sign in (("left", 1.0), ("right", -1.0)):
        mount = world.add_body(name=f"{side}_mount", pos=[config.base_x, sign * config.base_y, h])
        contype, conaffinity = ARM_BITS[side]
        arms[side] = add_follower(
            spec, mount, f"{side}_", config.follower, contype=contype, conaffinity=conaffinity
        )
        spec.body(f"{side}_gripper").add_camera(
            name=f"{side}_wrist",
            pos=[0.06, 0, 0.02],
            quat=_look_at(np.array([0.06, 0, 0.02]), np.array([0, 0, 0.2]), up=(1, 0, 0)),
            fovy=75,
        )
    center = np.array([config.table_center_x, 0, h])
    views = {
        "front": np.array([config.table_center_x + 1.1, 0, h + 0.6]),
        "left": np.array([config.table_center_x, 1.1, h + 0.5]),
        "right": np.array([config.table_center_x, -1.1, h + 0.5]),
    }
    for name, eye in views.items():
        world.add_camera(name=name, pos=eye, quat=_look_at(eye, center), fovy=55)
    if add_objects is not None:
        add_objects(spec, config)
    home = np.concatenate([HOME_Q, [0, 0]])
    spec.add_key(name="home", qpos=_home_qpos(spec, home), act=np.tile(HOME_Q, 2))
    return FollowerScene(spec=spec, arms=arms, config=config, cameras=CAMERAS)


def _home_qpos(spec: mujoco.MjSpec, arm_home: np.ndarray) -> np.ndarray:
    """Home keyframe qpos: both arms at home, every object where the spec puts it."""
    model = spec.compile()
    qpos = model.qpos0.copy()
    for side in SIDES:
        for i, value in enumerate(arm_home[:7]):
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{side}_joint{i + 1}")
            qpos[model.jnt_qposadr[jid]] = value
    return qpos


@dataclass
class LeaderScene:
    """The leader world as a spec plus the names it holds."""

    spec: mujoco.MjSpec
    arms: dict[str, LeaderHandles]
    config: LeaderSceneConfig


def build_leader_scene(config: LeaderSceneConfig = LeaderSceneConfig()) -> LeaderScene:
    """Two leaders on a desk, in a world of their own (no contacts at all)."""
    spec = mujoco.MjSpec()
    spec.modelname = "teleguide_leaders"
    spec.compiler.degree = False
    spec.option.timestep = config.timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    arms: dict[str, LeaderHandles] = {}
    for side, sign in (("left", 1.0), ("right", -1.0)):
        mount = spec.worldbody.add_body(name=f"{side}_mount", pos=[0, sign * config.base_y, 0])
        arms[side] = add_leader(spec, mount, f"{side}_", config.leader)
        hand = spec.body(arms[side].arm.flange_body).add_body(
            name=f"{side}_hand", pos=list(config.hand_grip)
        )
        hand.mass = config.hand_mass
        hand.inertia = hand_inertia(config.hand_mass)
        hand.explicitinertial = True
        hand.gravcomp = 1.0
    model = spec.compile()
    qpos = model.qpos0.copy()
    for side in SIDES:
        for i, value in enumerate(HOME_Q):
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{side}_joint{i + 1}")
            qpos[model.jnt_qposadr[jid]] = value
    spec.add_key(name="home", qpos=qpos)
    return LeaderScene(spec=spec, arms=arms, config=config)
