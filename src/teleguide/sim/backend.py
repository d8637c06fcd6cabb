"""Simulated backend: the follower world and the leader world behind the interfaces.

:class:`SimPlatform` owns both MuJoCo worlds and advances them one servo tick at a
time; :class:`SimFollowerPair` and :class:`SimLeaderPair` are the :class:`Robot` and
:class:`Teleoperator` views of it. Hands (the simulated operator) act on the leaders
through :meth:`SimLeaderPair.set_hand_torque`, never through the servos.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import NamedTuple

import mujoco
import numpy as np

from teleguide._indexing import grid_view
from teleguide.arms import SIDES
from teleguide.robot.coupling import JointCoupling
from teleguide.sim.scene import (
    FollowerScene,
    LeaderScene,
    LeaderSceneConfig,
    SceneConfig,
    build_follower_scene,
    build_leader_scene,
    hand_inertia,
)
from teleguide.teleop.gravity import GravityCompensation
from teleguide.teleop.interfaces import Robot, Teleoperator, check_keys
from teleguide.teleop.methods import ForceFeedbackConfig, make_leader_law
from teleguide.teleop.session import Session, SessionConfig

MAX_HAND_TORQUE = 10.0  # Nm; a human wrist and arm on a light leader, never more


def _ids(model: mujoco.MjModel, kind: mujoco.mjtObj, names: list[str] | tuple[str, ...]):
    ids = [mujoco.mj_name2id(model, kind, n) for n in names]
    missing = [n for n, i in zip(names, ids, strict=True) if i < 0]
    if missing:
        raise KeyError(f"model has no {kind.name} named {missing}")
    return np.array(ids)


@dataclass(frozen=True)
class PlatformConfig:
    """Both worlds and the leader-follower coupling."""

    scene: SceneConfig = SceneConfig()
    leaders: LeaderSceneConfig = field(default_factory=LeaderSceneConfig)
    couplings: Mapping[str, JointCoupling] | None = None  # None: matched identity


class ContactTorque:
    """Joint torques from contact constraint rows only (no joint friction, no limits).

    ``qfrc = J^T f`` restricted to the solver's contact rows is the torque contacts
    apply to the joints; the arm's external torque is the opposite, what its joints
    exert against the contact (the sign a real arm's torque estimate has).
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self._force = np.zeros(0)
        self.qfrc = np.zeros(model.nv)

    def update(self, data: mujoco.MjData) -> np.ndarray:
        """Contact torque on every dof (nv,), as applied by the contacts in the last step."""
        nefc = data.nefc
        if self._force.size < nefc:
            self._force = np.zeros(max(nefc, 2 * self._force.size, 64))
        # MuJoCo orders rows equality, friction, limit, then contacts.
        first_contact = data.ne + data.nf + data.nl
        if nefc > first_contact:  # only then is there a force to gather
            force = self._force[:nefc]
            force[:first_contact] = 0.0
            force[first_contact:] = data.efc_force[first_contact:]
            mujoco.mj_mulJacTVec(self.model, data, self.qfrc, force)
        else:
            self.qfrc[:] = 0.0
        return self.qfrc


def _bounded_rows(
    given: Mapping[str, np.ndarray],
    keys: tuple[str, ...],
    scratch: np.ndarray,
    out: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
) -> tuple[list[int], int]:
    """Both arms' rows of a command (``given[keys[i]]`` into row ``i``), non-finite entries
    replaced by 0 and clamped to ``[low, high]``, into ``out``; a row whose key is absent
    keeps what ``out`` held (already finite and in range, it clamps to itself). Returns the
    rows given and the count of non-finite entries replaced. One check and one clamp for
    both arms, each servo tick."""
    rows = []
    for i, key in enumerate(keys):
        value = given.get(key)
        if value is None:
            scratch[i] = out[i]
        else:
            scratch[i] = value  # (7,) by check_keys, converted to float by the copy
            rows.append(i)
    rejected = 0
    if not math.isfinite(float(np.vdot(scratch, scratch))):  # cheaper than isfinite().all()
        bad = ~np.isfinite(scratch)
        rejected = int(bad.sum())
        scratch[bad] = 0.0
    np.minimum(scratch, high, out=out)
    np.maximum(out, low, out=out)
    return rows, rejected


class SimPlatform:
    """Follower and leader worlds stepped together at the servo period."""

    def __init__(
        self,
        config: PlatformConfig = PlatformConfig(),
        follower_scene: FollowerScene | None = None,
        leader_scene: LeaderScene | None = None,
    ) -> None:
        self.config = config
        self.follower_scene = follower_scene or build_follower_scene(config.scene)
        self.leader_scene = leader_scene or build_leader_scene(config.leaders)
        self.model = self.follower_scene.spec.compile()
        self.data = mujoco.MjData(self.model)
        self.leader_model = self.leader_scene.spec.compile()
        self.leader_data = mujoco.MjData(self.leader_model)
        if abs(self.model.opt.timestep - self.leader_model.opt.timestep) > 1e-12:
            raise ValueError("follower and leader worlds must share one timestep")
        self.dt = float(self.model.opt.timestep)
        m, lm = self.model, self.leader_model
        J, A = mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_ACTUATOR
        self.arm_joints, self.arm_servos, self.arm_dampers = {}, {}, {}
        self.fingers, self.finger_servos = {}, {}
        self.leader_joints, self.leader_motors, self.trigger = {}, {}, {}
        for side in SIDES:
            fh, lh = self.follower_scene.arms[side], self.leader_scene.arms[side]
            self.arm_joints[side] = _ids(m, J, fh.arm.joints)
            self.arm_servos[side] = _ids(m, A, fh.joint_servos)
            self.arm_dampers[side] = _ids(m, A, fh.joint_dampers)
            self.fingers[side] = _ids(m, J, fh.gripper.joints)
            self.finger_servos[side] = _ids(m, A, fh.gripper.actuators)
            self.leader_joints[side] = _ids(lm, J, lh.arm.joints)
            self.leader_motors[side] = _ids(lm, A, lh.motors)
            self.trigger[side] = _ids(lm, J, [lh.trigger_joint])[0]
        lower = m.jnt_range[self.arm_joints["left"], 0]
        upper = m.jnt_range[self.arm_joints["left"], 1]
        couplings = config.couplings or {s: JointCoupling.matched(lower, upper) for s in SIDES}
        self.couplings: dict[str, JointCoupling] = {s: couplings[s] for s in SIDES}
        self.hand_bodies = np.array(
            [mujoco.mj_name2id(lm, mujoco.mjtObj.mjOBJ_BODY, f"{s}_hand") for s in SIDES]
        )
        # The leaders' gravity compensation knows the leaders, not the hands on them (a
        # real one computes it from the arm's URDF); the hands hold their own weight.
        self.gravity_model = copy.copy(lm)
        self.gravity_model.body_mass[self.hand_bodies] = 0.0
        self.contact = ContactTorque(m)
        self.finger_stroke = {s: float(m.jnt_range[self.fingers[s][0], 1]) for s in SIDES}
        self.trigger_travel = {s: float(lm.jnt_range[self.trigger[s], 1]) for s in SIDES}
        self.time = 0.0
        self.reset()

    def set_hand_mass(self, mass: float) -> None:
        """The mass (kg) of the operator's hands on the leaders, from the next step on."""
        if not math.isfinite(mass) or mass < 0:
            raise ValueError(f"hand mass must be finite and >= 0 kg; got {mass}")
        self.leader_model.body_mass[self.hand_bodies] = mass
        self.leader_model.body_inertia[self.hand_bodies] = hand_inertia(mass)

    def qadr(self, model: mujoco.MjModel, joints: np.ndarray) -> np.ndarray:
        """qpos addresses of joints."""
        return model.jnt_qposadr[joints]

    def dadr(self, model: mujoco.MjModel, joints: np.ndarray) -> np.ndarray:
        """dof addresses of joints."""
        return model.jnt_dofadr[joints]

    def reset(self, follower_q: Mapping[str, np.ndarray] | None = None) -> None:
        """Both worlds at the home keyframe (or ``follower_q``), leaders matched to them."""
        mujoco.mj_resetDataKeyframe(self.model, self.data, 0)
        mujoco.mj_resetData(self.leader_model, self.leader_data)
        for side in SIDES:
            if follower_q is not None:
                q = self._checked_pose(side, follower_q[side])
                self.data.qpos[self.qadr(self.model, self.arm_joints[side])] = q
                self.data.act[self.model.actuator_actadr[self.arm_servos[side]]] = q
            q_f = self.data.qpos[self.qadr(self.model, self.arm_joints[side])]
            q_l = self.couplings[side].to_leader(q_f)
            self.leader_data.qpos[self.qadr(self.leader_model, self.leader_joints[side])] = q_l
        mujoco.mj_forward(self.model, self.data)
        mujoco.mj_forward(self.leader_model, self.leader_data)
        self.contact.update(self.data)
        self.time = 0.0

    def _checked_pose(self, side: str, q) -> np.ndarray:
        joints = self.arm_joints[side]
        q = np.asarray(q, dtype=float)
        if q.shape != (len(joints),) or not np.isfinite(q).all():
            raise ValueError(f"{side} pose must be {len(joints)} finite angles, got {q!r}")
        lo, hi = self.model.jnt_range[joints].T
        outside = np.flatnonzero((q < lo) | (q > hi))
        if outside.size:
            names = [f"{side}_joint{i + 1}" for i in outside]
            raise ValueError(f"{side} pose is outside the joint limits at {names}")
        return q

    def step(self) -> None:
        """Advance both worlds by one servo period."""
        mujoco.mj_step(self.leader_model, self.leader_data)
        mujoco.mj_step(self.model, self.data)
        self.contact.update(self.data)
        self.time += self.dt

    def step_followers(self) -> None:
        """Advance the follower world only (methods without a leader arm)."""
        mujoco.mj_step(self.model, self.data)
        self.contact.update(self.data)
        self.time += self.dt

    def robot(self) -> SimFollowerPair:
        """The follower pair as a :class:`Robot`."""
        return SimFollowerPair(self)

    def teleoperator(self) -> SimLeaderPair:
        """The leader pair as a :class:`Teleoperator`."""
        return SimLeaderPair(self)


class FollowerBuffers(NamedTuple):
    """Where the followers' state is read and their commands written, both arms as rows
    (views of MuJoCo's buffers), and the limits the commands are held to: what a batch of
    episodes in lockstep reads and writes directly."""

    qpos: np.ndarray  # (2, 7) rad
    qvel: np.ndarray  # (2, 7) rad/s
    contact: np.ndarray  # (2, 7) Nm, the contact torque on the joints (minus tau_ext)
    finger_a: np.ndarray  # (2, 1) m
    finger_b: np.ndarray  # (2, 1) m
    half_per_stroke: np.ndarray  # (2, 1) 1/m: the mean of the fingers over the stroke
    servo: np.ndarray  # (2, 7) the joint servos' velocity commands
    damper: np.ndarray  # (2, 7) and the dampers'
    fingers: np.ndarray  # (2, n) the finger servos' positions, m
    stroke: np.ndarray  # (2,) m
    vmin: np.ndarray  # (2, 7) rad/s
    vmax: np.ndarray  # (2, 7) rad/s


class LeaderBuffers(NamedTuple):
    """As :class:`FollowerBuffers`, for the leaders."""

    qpos: np.ndarray  # (2, 7) rad
    qvel: np.ndarray  # (2, 7) rad/s
    trigger: np.ndarray  # (2,) rad
    travel: np.ndarray  # (2,) rad, the trigger's full squeeze
    motor: np.ndarray  # (2, 7) Nm, the leader motors' torque commands
    tau_min: np.ndarray  # (2, 7) Nm
    tau_max: np.ndarray  # (2, 7) Nm
    hand: np.ndarray  # (2, 7) Nm, the hands' torque on the leader joints
    squeeze: np.ndarray  # (2,) Nm, on the triggers


class SimFollowerPair(Robot):
    """The simulated xArm 7 pair."""

    name = "sim_xarm7_pair"

    def __init__(self, platform: SimPlatform) -> None:
        self.p = platform
        m, d = platform.model, platform.data
        self._features = self.action_features
        self._sent = {k: np.zeros(s) for k, s in self._features.items()}
        # Both arms are read and commanded as (side, joint) arrays, each copied from or
        # to a view of MuJoCo's buffer at the two arms' entries in one call; the
        # observation's and the sent command's per-side entries are views of their rows.
        didx = np.stack([platform.dadr(m, platform.arm_joints[s]) for s in SIDES])
        self._qpos = grid_view(
            d.qpos, np.stack([platform.qadr(m, platform.arm_joints[s]) for s in SIDES]), "joints"
        )
        self._qvel = grid_view(d.qvel, didx, "joint velocities")
        self._contact = grid_view(platform.contact.qfrc, didx, "joint torques")
        fingers = grid_view(
            d.qpos, np.stack([platform.qadr(m, platform.fingers[s]) for s in SIDES]), "fingers"
        )
        self._finger_a, self._finger_b = fingers[:, :1], fingers[:, 1:]
        self._half_per_stroke = np.array([[0.5 / platform.finger_stroke[s]] for s in SIDES])
        self._pos, self._vel, self._tau = (np.zeros(self._qpos.shape) for _ in range(3))
        self._grip = np.zeros((len(SIDES), 1))
        self._obs = {}
        for i, s in enumerate(SIDES):
            self._obs[f"{s}_joint.pos"] = self._pos[i]
            self._obs[f"{s}_joint.vel"] = self._vel[i]
            self._obs[f"{s}_joint.tau_ext"] = self._tau[i]
            self._obs[f"{s}_gripper.pos"] = self._grip[i]
        servos = np.stack([platform.arm_servos[s] for s in SIDES])
        self._servo = grid_view(d.ctrl, servos, "joint servos")
        self._damper = grid_view(
            d.ctrl, np.stack([platform.arm_dampers[s] for s in SIDES]), "joint dampers"
        )
        self._finger_ctrl = grid_view(
            d.ctrl, np.stack([platform.finger_servos[s] for s in SIDES]), "finger servos"
        )
        self._vmax = m.actuator_ctrlrange[servos, 1].copy()
        self._vmin = -self._vmax
        self._asked = np.zeros(self._vmax.shape)  # the commanded velocities, both arms
        self._sent_vel = np.zeros(self._vmax.shape)  # and after clamping
        self._vel_keys = tuple(f"{s}_joint.vel" for s in SIDES)
        for i, key in enumerate(self._vel_keys):
            self._sent[key] = self._sent_vel[i]
        # Per side, what the gripper command needs, looked up once.
        self._grip_plan = [
            (i, f"{s}_gripper.pos", self._sent[f"{s}_gripper.pos"], platform.finger_stroke[s])
            for i, s in enumerate(SIDES)
        ]
        self.rejected_commands = 0  # count of non-finite command entries replaced by a stop

    def buffers(self) -> FollowerBuffers:
        """The views and limits behind :meth:`get_observation` and :meth:`send_action`."""
        return FollowerBuffers(
            qpos=self._qpos,
            qvel=self._qvel,
            contact=self._contact,
            finger_a=self._finger_a,
            finger_b=self._finger_b,
            half_per_stroke=self._half_per_stroke,
            servo=self._servo,
            damper=self._damper,
            fingers=self._finger_ctrl,
            stroke=np.array([stroke for _, _, _, stroke in self._grip_plan]),
            vmin=self._vmin,
            vmax=self._vmax,
        )

    def get_observation(self) -> dict[str, np.ndarray]:
        """See :meth:`Robot.get_observation`."""
        self._pos[...] = self._qpos
        self._vel[...] = self._qvel
        np.negative(self._contact, out=self._tau)
        np.add(self._finger_a, self._finger_b, out=self._grip)
        self._grip *= self._half_per_stroke  # mean of the two fingers over the stroke
        return self._obs

    def joint_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint positions, velocities and external torques of the last observation, one
        row per side in ``SIDES`` order (the buffers its per-side entries are views of)."""
        return self._pos, self._vel, self._tau

    def send_action(self, action: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """See :meth:`Robot.send_action`. Velocities clamp to the servo limit."""
        check_keys(action, self._features, "action")
        sent = self._sent_vel
        given, rejected = _bounded_rows(
            action, self._vel_keys, self._asked, sent, self._vmin, self._vmax
        )
        self.rejected_commands += rejected
        if len(given) == len(SIDES):
            self._servo[...] = sent
            self._damper[...] = sent
        else:
            for i in given:
                self._servo[i] = sent[i]
                self._damper[i] = sent[i]
        for i, grip_key, held, stroke in self._grip_plan:
            grip = action.get(grip_key)
            if grip is not None:
                if type(grip) is np.ndarray and grip.shape == (1,):
                    g = float(grip[0])
                else:
                    g = float(np.asarray(grip, dtype=float).reshape(-1)[0])
                if not math.isfinite(g):
                    self.rejected_commands += 1
                    g = held[0]  # hold the last command
                g = min(max(g, 0.0), 1.0)
                held[0] = g
                self._finger_ctrl[i] = g * stroke
        return self._sent


class SimLeaderPair(Teleoperator):
    """The simulated leader pair."""

    name = "sim_leader_pair"

    def __init__(self, platform: SimPlatform) -> None:
        self.p = platform
        lm, ld = platform.leader_model, platform.leader_data
        self._feedback = self.feedback_features
        # As for the followers: both arms through views of MuJoCo's buffers (grid_view),
        # the per-side entries views of the rows of (side, joint) arrays.
        didx = np.stack([platform.dadr(lm, platform.leader_joints[s]) for s in SIDES])
        qidx = np.stack([platform.qadr(lm, platform.leader_joints[s]) for s in SIDES])
        self._qpos = grid_view(ld.qpos, qidx, "leader joints")
        self._qvel = grid_view(ld.qvel, didx, "leader joint velocities")
        tidx = np.array([lm.jnt_qposadr[platform.trigger[s]] for s in SIDES])
        self._trigger = grid_view(ld.qpos, tidx, "triggers")
        self._travel = np.array([platform.trigger_travel[s] for s in SIDES])
        self._pos, self._vel = np.zeros(qidx.shape), np.zeros(qidx.shape)
        self._closure = np.zeros(len(SIDES))
        self._act = {}
        for i, s in enumerate(SIDES):
            self._act[f"{s}_joint.pos"] = self._pos[i]
            self._act[f"{s}_joint.vel"] = self._vel[i]
            self._act[f"{s}_gripper.pos"] = self._closure[i : i + 1]
        motors = np.stack([platform.leader_motors[s] for s in SIDES])
        self._motor = grid_view(ld.ctrl, motors, "leader motors")
        self._n = {s: len(platform.leader_joints[s]) for s in SIDES}
        self._tau_max = lm.actuator_ctrlrange[motors, 1].copy()
        self._tau_min = -self._tau_max
        self._asked = np.zeros(self._tau_max.shape)  # the feedback torques, both arms
        self._rendered = np.zeros(self._tau_max.shape)  # and after saturation
        self.rendered = {s: self._rendered[i] for i, s in enumerate(SIDES)}  # row views
        self._effort_keys = tuple(f"{s}_joint.effort" for s in SIDES)
        self._hand = np.zeros(didx.shape)
        self._squeeze = np.zeros(len(SIDES))
        # Where the hands and the triggers act.
        self._applied = grid_view(ld.qfrc_applied, didx, "leader joint dofs")
        trigger_dofs = np.array([lm.jnt_dofadr[platform.trigger[s]] for s in SIDES])
        self._applied_trigger = grid_view(ld.qfrc_applied, trigger_dofs, "trigger dofs")
        self.rejected_feedback = 0

    def buffers(self) -> LeaderBuffers:
        """The views and limits behind :meth:`get_action`, :meth:`send_feedback` and
        :meth:`set_hand_torques`."""
        return LeaderBuffers(
            qpos=self._qpos,
            qvel=self._qvel,
            trigger=self._trigger,
            travel=self._travel,
            motor=self._motor,
            tau_min=self._tau_min,
            tau_max=self._tau_max,
            hand=self._applied,
            squeeze=self._applied_trigger,
        )

    def get_action(self) -> dict[str, np.ndarray]:
        """See :meth:`Teleoperator.get_action`."""
        self._pos[...] = self._qpos
        self._vel[...] = self._qvel
        np.divide(self._trigger, self._travel, out=self._closure)
        np.minimum(self._closure, 1.0, out=self._closure)
        np.maximum(self._closure, 0.0, out=self._closure)
        return self._act

    def joint_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions and velocities of the last reading, one row per side in
        ``SIDES`` order (the buffers its per-side entries are views of)."""
        return self._pos, self._vel

    def send_feedback(self, feedback: Mapping[str, np.ndarray]) -> None:
        """See :meth:`Teleoperator.send_feedback`. The motors saturate at their limit."""
        check_keys(feedback, self._feedback, "feedback")
        rendered = self._rendered
        given, rejected = _bounded_rows(
            feedback, self._effort_keys, self._asked, rendered, self._tau_min, self._tau_max
        )
        self.rejected_feedback += rejected
        if len(given) == len(SIDES):
            self._motor[...] = rendered
        else:
            for i in given:
                self._motor[i] = rendered[i]

    def set_hand_torque(self, side: str, joint_torque: np.ndarray, trigger_torque: float = 0.0):
        """The operator's hand on one leader: joint torques (Nm) and trigger squeeze
        (the other hand keeps what it applies)."""
        if side not in SIDES:
            raise KeyError(f"unknown side {side!r}; expected one of {SIDES}")
        tau = np.asarray(joint_torque, dtype=float)
        if tau.shape != (self._n[side],):
            raise ValueError(f"hand torque has shape {tau.shape}, expected ({self._n[side]},)")
        torques, squeezes = self._hand.copy(), self._squeeze.copy()
        i = SIDES.index(side)
        torques[i], squeezes[i] = tau, trigger_torque
        self.set_hand_torques(torques, squeezes)

    def set_hand_torques(self, joint_torques: np.ndarray, trigger_torques: np.ndarray) -> None:
        """Both hands on their leaders: joint torques (Nm), one row per side in ``SIDES``
        order, and trigger squeezes. Non-finite entries apply nothing; each hand is
        bounded to what a wrist and arm exert."""
        tau = np.asarray(joint_torques, dtype=float)
        if tau.shape != self._hand.shape:
            raise ValueError(f"hand torques have shape {tau.shape}, expected {self._hand.shape}")
        if not math.isfinite(float(np.vdot(tau, tau))):
            tau = np.where(np.isfinite(tau), tau, 0.0)
        np.minimum(tau, MAX_HAND_TORQUE, out=self._hand)
        np.maximum(self._hand, -MAX_HAND_TORQUE, out=self._hand)
        if len(trigger_torques) != len(self._squeeze):
            raise ValueError(
                f"need {len(self._squeeze)} trigger torques, got {len(trigger_torques)}"
            )
        self._applied[...] = self._hand
        for i in range(len(self._squeeze)):
            s = float(trigger_torques[i])
            self._squeeze[i] = min(max(s, -1.0), 1.0) if math.isfinite(s) else 0.0
        self._applied_trigger[...] = self._squeeze


def make_sim_session(
    method: str = "factr",
    platform: SimPlatform | None = None,
    session_config: SessionConfig | None = None,
    gravity_gain: float = 1.0,
) -> tuple[SimPlatform, Session]:
    """A ready session on the simulated platform with the named method."""
    platform = platform or SimPlatform()
    config = session_config or SessionConfig(servo_dt=platform.dt)
    if abs(config.servo_dt - platform.dt) > 1e-12:
        raise ValueError(f"servo_dt {config.servo_dt} differs from the physics step {platform.dt}")
    lm = platform.leader_model
    dofs = {s: platform.dadr(lm, platform.leader_joints[s]) for s in SIDES}
    gravity = GravityCompensation(platform.gravity_model, dofs, gravity_gain)
    session = Session(
        robot=platform.robot(),
        teleop=platform.teleoperator(),
        method=make_leader_law(
            method, gravity, platform.couplings, ForceFeedbackConfig(servo_dt=config.servo_dt)
        ),
        couplings=platform.couplings,
        advance=platform.step,
        config=config,
    )
    return platform, session
