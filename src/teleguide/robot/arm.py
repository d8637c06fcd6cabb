"""Procedural 7-DoF arms: the UFACTORY xArm 7 follower and its matched leader.

Both are built with ``mujoco.MjSpec`` from one modified-DH table, so the leader is
kinematically matched to the follower by construction: same joint axes and order,
links scaled by a factor.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import mujoco
import numpy as np

from teleguide.robot.dh import MDHJoint, mdh_body_offset

PI = float(np.pi)

# UFACTORY, "Kinematic and Dynamic Parameters of xArm 7" (modified DH, mm -> m).
XARM7_MDH: tuple[MDHJoint, ...] = (
    MDHJoint(alpha=0.0, a=0.0, d=0.267),
    MDHJoint(alpha=-PI / 2, a=0.0, d=0.0),
    MDHJoint(alpha=PI / 2, a=0.0, d=0.293),
    MDHJoint(alpha=PI / 2, a=0.0525, d=0.0),
    MDHJoint(alpha=PI / 2, a=0.0775, d=0.3425),
    MDHJoint(alpha=PI / 2, a=0.0, d=0.0),
    MDHJoint(alpha=-PI / 2, a=0.076, d=0.097),
)


@dataclass(frozen=True)
class ArmParams:
    """Everything needed to build one arm. Lengths in m, masses in kg, torques in Nm."""

    name: str
    mdh: tuple[MDHJoint, ...]
    link_mass: tuple[float, ...]
    # Centre of mass of each link in its own (DH) frame.
    link_com: tuple[tuple[float, float, float], ...]
    joint_range: tuple[tuple[float, float], ...]
    torque_limit: tuple[float, ...]
    # Radius of the capsule that stands for each link's collision shell.
    link_radius: tuple[float, ...]
    joint_damping: tuple[float, ...]  # viscous, Nm s/rad
    joint_friction: tuple[float, ...]  # Coulomb (frictionloss), Nm
    armature: tuple[float, ...]  # reflected rotor inertia, kg m^2
    base_mass: float = 1.0
    base_radius: float = 0.06
    scale: float = 1.0

    @property
    def n_joints(self) -> int:
        """Number of arm joints (7 for both arms here)."""
        return len(self.mdh)

    def scaled_mdh(self) -> tuple[MDHJoint, ...]:
        """The DH table with lengths multiplied by ``scale``."""
        s = self.scale
        return tuple(replace(j, a=j.a * s, d=j.d * s) for j in self.mdh)


# Home pose: elbow up, gripper pointing straight down 0.4 m in front of the base.
XARM7_HOME = np.array([0.0, -0.25, 0.0, 0.9, 0.0, 1.15, 0.0])

# Joint limits of the xArm 7 (rad); joints 1, 3, 5 and 7 turn +-360 degrees.
_XARM7_RANGE = (
    (-2 * PI, 2 * PI),
    (-2.059, 2.0944),
    (-2 * PI, 2 * PI),
    (-0.19198, 3.927),
    (-2 * PI, 2 * PI),
    (-1.69297, PI),
    (-2 * PI, 2 * PI),
)

XARM7 = ArmParams(
    name="xarm7",
    mdh=XARM7_MDH,
    # UFACTORY's published link masses ("Kinematic and Dynamic Parameters of xArm 7").
    link_mass=(2.177, 1.716, 1.485, 1.574, 1.209, 1.214, 0.17),
    # Centres of mass after UFACTORY's published inertial frames for the xArm 7.
    link_com=(
        (0.0002, 0.0290, -0.0123),
        (0.0002, -0.1286, 0.0174),
        (0.0466, -0.0246, -0.0077),
        (0.0705, -0.1158, 0.0120),
        (-0.0003, 0.0160, -0.0260),
        (0.0647, 0.0328, 0.0214),
        (0.0, -0.0068, -0.0110),
    ),
    joint_range=_XARM7_RANGE,
    torque_limit=(50.0, 50.0, 30.0, 30.0, 30.0, 20.0, 20.0),
    link_radius=(0.060, 0.055, 0.050, 0.050, 0.045, 0.045, 0.040),
    joint_damping=(1.0, 1.0, 0.5, 0.5, 0.3, 0.2, 0.2),
    joint_friction=(0.6, 0.6, 0.4, 0.4, 0.3, 0.2, 0.2),
    armature=(0.10, 0.10, 0.05, 0.05, 0.03, 0.02, 0.02),
    base_mass=2.0,
)


def leader_params(follower: ArmParams = XARM7, scale: float = 0.75) -> ArmParams:
    """A light, kinematically matched leader: same joints, scaled links, gram-scale masses.

    Masses, friction and rotor inertia are those of a 3D-printed arm on small
    Dynamixel-class servos (FACTR/GELLO class hardware); torque saturates at 1.5 Nm.
    """
    return replace(
        follower,
        name=f"{follower.name}_leader",
        link_mass=(0.090, 0.080, 0.060, 0.060, 0.045, 0.040, 0.030),
        link_com=tuple((scale * x, scale * y, scale * z) for x, y, z in follower.link_com),
        torque_limit=(1.5,) * follower.n_joints,
        link_radius=tuple(0.5 * scale * r for r in follower.link_radius),
        joint_damping=(0.004,) * follower.n_joints,
        joint_friction=(0.004,) * follower.n_joints,
        # Reflected rotor inertia of a 288:1 geared Dynamixel XL330-class servo.
        armature=(3e-3,) * follower.n_joints,
        base_mass=0.3,
        base_radius=0.03,
        scale=scale,
    )


@dataclass
class ArmHandles:
    """Names of what :func:`add_arm` created, to look ids up after compiling."""

    prefix: str
    bodies: list[str] = field(default_factory=list)
    joints: list[str] = field(default_factory=list)
    flange_body: str = ""


def _link_inertia(mass: float, length: float, radius: float) -> np.ndarray:
    """Diagonal inertia of a solid cylinder, a stand-in for a link shell."""
    length = max(length, 2 * radius)
    transverse = mass * (3 * radius**2 + length**2) / 12.0
    axial = 0.5 * mass * radius**2
    return np.array([transverse, transverse, axial])


def add_arm(
    parent: mujoco.MjsBody,
    params: ArmParams,
    prefix: str,
    *,
    contype: int = 0,
    conaffinity: int = 0,
    rgba: tuple[float, float, float, float] = (0.92, 0.92, 0.92, 1.0),
) -> ArmHandles:
    """Add an arm (base + 7 links) under ``parent`` and return the names it used.

    Each link body sits at the fixed part of its DH transform and turns about its own
    z axis, so the flange frame equals the DH table's frame 7. Collision shells are
    capsules along each link's two DH segments (``a`` then ``d``).
    """
    handles = ArmHandles(prefix=prefix)
    table = params.scaled_mdh()
    base = parent.add_body(name=f"{prefix}base")
    base.mass = params.base_mass
    base.inertia = _link_inertia(params.base_mass, table[0].d, params.base_radius)
    base.ipos = [0, 0, 0.5 * table[0].d]
    base.explicitinertial = True
    base.add_geom(
        name=f"{prefix}base_geom",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        fromto=[0, 0, 0, 0, 0, 0.75 * table[0].d],
        size=[params.base_radius, 0, 0],
        rgba=rgba,
        contype=contype,
        conaffinity=conaffinity,
    )
    handles.bodies.append(base.name)
    body = base
    for i, joint in enumerate(table):
        pos, quat = mdh_body_offset(joint)
        body = body.add_body(name=f"{prefix}link{i + 1}", pos=pos, quat=quat)
        next_pos = (
            mdh_body_offset(table[i + 1])[0] if i + 1 < len(table) else np.array([0, 0, 0.02])
        )
        radius = params.link_radius[i]
        body.mass = params.link_mass[i]
        body.ipos = list(params.link_com[i])
        body.inertia = _link_inertia(body.mass, float(np.linalg.norm(next_pos)), radius)
        body.explicitinertial = True
        lo, hi = params.joint_range[i]
        body.add_joint(
            name=f"{prefix}joint{i + 1}",
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=[0, 0, 1],
            range=[lo, hi],
            limited=mujoco.mjtLimited.mjLIMITED_TRUE,
            damping=params.joint_damping[i],
            frictionloss=params.joint_friction[i],
            armature=params.armature[i],
        )
        # A joint housing around the axis, then the two straight DH segments.
        body.add_geom(
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            fromto=[0, 0, -radius, 0, 0, radius],
            size=[radius * 1.05, 0, 0],
            rgba=rgba,
            contype=contype,
            conaffinity=conaffinity,
        )
        elbow = np.array([next_pos[0], 0.0, 0.0])
        for start, end in ((np.zeros(3), elbow), (elbow, next_pos)):
            if np.linalg.norm(end - start) > 1e-4:
                body.add_geom(
                    type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                    fromto=[*start, *end],
                    size=[radius, 0, 0],
                    rgba=rgba,
                    contype=contype,
                    conaffinity=conaffinity,
                )
        handles.bodies.append(body.name)
        handles.joints.append(f"{prefix}joint{i + 1}")
    handles.flange_body = body.name
    return handles
