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

import mujoco
import numpy as np

from teleguide._indexing import fast_index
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
        force = self._force[:nefc]
        # MuJoCo orders rows equality, friction, limit, then contacts.
        first_contact = data.ne + data.nf + data.nl
        force[:first_contact] = 0.0
        force[first_contact:] = data.efc_force[first_contact:]
        if nefc > first_contact:
            mujoco.mj_mulJacTVec(self.model, data, self.qfrc, force)
        else:
            self.qfrc[:] = 0.0
        return self.qfrc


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


class SimFollowerPair(Robot):
    """The simulated xArm 7 pair."""

    name = "sim_xarm7_pair"

    def __init__(self, platform: SimPlatform) -> None:
        self.p = platform
        m = platform.model
        self._features = self.action_features
        self._sent = {k: np.zeros(s) for k, s in self._features.items()}
        # Both arms read with one gather per quantity into (side, joint) buffers; the
        # observation's per-side entries are views of their rows.
        self._qidx = np.stack([platform.qadr(m, platform.arm_joints[s]) for s in SIDES])
        self._didx = np.stack([platform.dadr(m, platform.arm_joints[s]) for s in SIDES])
        self._fidx = np.stack([platform.qadr(m, platform.fingers[s]) for s in SIDES])
        self._half_per_stroke = np.array([[0.5 / platform.finger_stroke[s]] for s in SIDES])
        self._pos, self._vel, self._tau = (np.zeros(self._qidx.shape) for _ in range(3))
        self._fingers, self._grip = np.zeros(self._fidx.shape), np.zeros((len(SIDES), 1))
        self._obs = {}
        for i, s in enumerate(SIDES):
            self._obs[f"{s}_joint.pos"] = self._pos[i]
            self._obs[f"{s}_joint.vel"] = self._vel[i]
            self._obs[f"{s}_joint.tau_ext"] = self._tau[i]
            self._obs[f"{s}_gripper.pos"] = self._grip[i]
        self._servo = {s: fast_index(platform.arm_servos[s]) for s in SIDES}
        self._fingers_ctrl = {s: fast_index(platform.finger_servos[s]) for s in SIDES}
        self._damper = {s: fast_index(platform.arm_dampers[s]) for s in SIDES}
        self._vmax = {s: m.actuator_ctrlrange[platform.arm_servos[s], 1].copy() for s in SIDES}
        self._vmin = {s: -v for s, v in self._vmax.items()}
        self.rejected_commands = 0  # count of non-finite command entries replaced by a stop
        # Per side, everything send_action needs, looked up once.
        self._plan = [
            (
                f"{s}_joint.vel",
                f"{s}_gripper.pos",
                self._sent[f"{s}_joint.vel"],
                self._vmax[s],
                self._vmin[s],
                self._servo[s],
                self._damper[s],
                self._fingers_ctrl[s],
                platform.finger_stroke[s],
            )
            for s in SIDES
        ]

    def get_observation(self) -> dict[str, np.ndarray]:
        """See :meth:`Robot.get_observation`."""
        d = self.p.data
        d.qpos.take(self._qidx, out=self._pos)
        d.qvel.take(self._didx, out=self._vel)
        self.p.contact.qfrc.take(self._didx, out=self._tau)
        np.negative(self._tau, out=self._tau)
        d.qpos.take(self._fidx, out=self._fingers)
        np.add(self._fingers[:, :1], self._fingers[:, 1:], out=self._grip)
        self._grip *= self._half_per_stroke  # mean of the two fingers over the stroke
        return self._obs

    def joint_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint positions, velocities and external torques of the last observation, one
        row per side in ``SIDES`` order (the buffers its per-side entries are views of)."""
        return self._pos, self._vel, self._tau

    def send_action(self, action: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """See :meth:`Robot.send_action`. Velocities clamp to the servo limit."""
        check_keys(action, self._features, "action")
        ctrl = self.p.data.ctrl
        for vel_key, grip_key, sent, vmax, vmin, servo, damper, fingers, stroke in self._plan:
            vel = action.get(vel_key)
            if vel is not None:
                if type(vel) is not np.ndarray or vel.dtype != np.float64:
                    vel = np.asarray(vel, dtype=float)
                if not math.isfinite(vel @ vel):  # cheaper than isfinite().all() per tick
                    bad = ~np.isfinite(vel)
                    self.rejected_commands += int(bad.sum())
                    vel = np.where(bad, 0.0, vel)
                np.minimum(vel, vmax, out=sent)
                np.maximum(sent, vmin, out=sent)
                ctrl[servo] = sent
                ctrl[damper] = sent
            grip = action.get(grip_key)
            if grip is not None:
                if type(grip) is np.ndarray and grip.shape == (1,):
                    g = float(grip[0])
                else:
                    g = float(np.asarray(grip, dtype=float).reshape(-1)[0])
                held = self._sent[grip_key]
                if not math.isfinite(g):
                    self.rejected_commands += 1
                    g = held[0]  # hold the last command
                g = min(max(g, 0.0), 1.0)
                held[0] = g
                ctrl[fingers] = g * stroke
        return self._sent


class SimLeaderPair(Teleoperator):
    """The simulated leader pair."""

    name = "sim_leader_pair"

    def __init__(self, platform: SimPlatform) -> None:
        self.p = platform
        lm = platform.leader_model
        self._feedback = self.feedback_features
        self._qidx = np.stack([platform.qadr(lm, platform.leader_joints[s]) for s in SIDES])
        self._didx = np.stack([platform.dadr(lm, platform.leader_joints[s]) for s in SIDES])
        self._tidx = np.array([lm.jnt_qposadr[platform.trigger[s]] for s in SIDES])
        self._travel = np.array([platform.trigger_travel[s] for s in SIDES])
        self._pos, self._vel = np.zeros(self._qidx.shape), np.zeros(self._qidx.shape)
        self._closure = np.zeros(len(SIDES))
        self._act = {}
        for i, s in enumerate(SIDES):
            self._act[f"{s}_joint.pos"] = self._pos[i]
            self._act[f"{s}_joint.vel"] = self._vel[i]
            self._act[f"{s}_gripper.pos"] = self._closure[i : i + 1]
        self._motor = {s: fast_index(platform.leader_motors[s]) for s in SIDES}
        self._n = {s: len(platform.leader_joints[s]) for s in SIDES}
        self.rendered = {s: np.zeros(self._n[s]) for s in SIDES}
        self._tau_max = {
            s: lm.actuator_ctrlrange[platform.leader_motors[s], 1].copy() for s in SIDES
        }
        self._tau_min = {s: -v for s, v in self._tau_max.items()}
        self._hand = np.zeros(self._didx.shape)
        self._squeeze = np.zeros(len(SIDES))
        # Per side: where its hand and trigger act, and the row holding its torques.
        self._hand_plan = [
            (fast_index(self._didx[i]), int(lm.jnt_dofadr[platform.trigger[s]]), self._hand[i])
            for i, s in enumerate(SIDES)
        ]
        self.rejected_feedback = 0

    def get_action(self) -> dict[str, np.ndarray]:
        """See :meth:`Teleoperator.get_action`."""
        d = self.p.leader_data
        d.qpos.take(self._qidx, out=self._pos)
        d.qvel.take(self._didx, out=self._vel)
        d.qpos.take(self._tidx, out=self._closure)
        self._closure /= self._travel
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
        d = self.p.leader_data
        for s in SIDES:
            tau = feedback.get(f"{s}_joint.effort")
            if tau is None:
                continue
            tau = np.asarray(tau, dtype=float)
            if not math.isfinite(tau @ tau):
                bad = ~np.isfinite(tau)
                self.rejected_feedback += int(bad.sum())
                tau = np.where(bad, 0.0, tau)
            np.minimum(tau, self._tau_max[s], out=self.rendered[s])
            np.maximum(self.rendered[s], self._tau_min[s], out=self.rendered[s])
            d.ctrl[self._motor[s]] = self.rendered[s]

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
        applied = self.p.leader_data.qfrc_applied
        for i, (dofs, trigger, hand) in enumerate(self._hand_plan):
            applied[dofs] = hand
            s = float(trigger_torques[i])
            s = min(max(s, -1.0), 1.0) if math.isfinite(s) else 0.0
            self._squeeze[i] = applied[trigger] = s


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
