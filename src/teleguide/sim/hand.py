"""The operator's hand on a leader's handle: a Cartesian impedance, seen in joint space.

A person holding a handle presents a stiffness and damping *at the hand*, not at each
joint of the device. Mapped through the leader's handle Jacobian ``J = [J_v; J_w]``
(from MuJoCo, at the grip point), the hand's joint stiffness is

    K_q = J_v^T K_x J_v + K_rot J_w^T J_w + k_null n n^T

with ``K_x`` an anisotropic 3x3 whose stiff axis runs along the shoulder-hand line,
and ``n`` the leader's self-motion (the unit null vector of the 6x7 ``J``), which a
grasp does not constrain: only a soft elbow preference holds it. The damping ``B_q`` has
the same form. The torque ``tau = c K_q (q_int - q) - c B_q (dq - dq_int)`` is the
Cartesian law ``J_v^T (K_x (x_int - x) - B_x (v - v_int)) + J_w^T (K_rot e_rot - B_rot
(w - w_int))`` to first order about the current pose, plus the posture term; ``c`` (1 to
``stiffening_max``) is the co-contraction of :class:`Stiffening`. The damping acts on the
deviation from the planned motion: the motion itself is driven feed-forward, as a person
moves the handle without braking their own reach.

``K_q`` and ``B_q`` change with the pose, slowly next to the servo rate: they are
recomputed every ``period`` ticks (20 ms by default) and held in between;
``benchmarks/hand_jacobian_hold.py`` measures that against a refresh every tick.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from teleguide.arms import N_JOINTS, SIDES
from teleguide.sim.backend import SimPlatform
from teleguide.sim.operator import ArmOperator, OperatorParams

# Where the operator's shoulders are, relative to each leader's base (m): the person sits
# behind the leaders, shoulders about 0.4 m apart and 0.3 m above the desk, as at a
# GELLO/FACTR station. It sets only the direction of the stiff axis of ``K_x``.
SHOULDER_OFFSET = {"left": (-0.30, -0.10, 0.30), "right": (-0.30, 0.10, 0.30)}


def hand_matrices(
    jacp: np.ndarray,
    jacr: np.ndarray,
    axis: np.ndarray,
    stiff: np.ndarray,
    damp: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """``K_q`` and ``B_q`` (n, 7, 7) of ``n`` hands from their handle Jacobians.

    ``jacp`` and ``jacr`` are (n, 3, 7); ``axis`` (n, 3) the unit shoulder-hand
    directions; ``stiff`` (n, 4) holds the stiffness along the axis and across it (N/m),
    rotational (Nm/rad) and in the null space (Nm/rad); ``damp`` (n, 3) the damping,
    translational (N s/m), rotational (Nm s/rad) and in the null space (Nm s/rad).
    """
    n = len(jacp)
    k_weights = _stiffness_weights(np.asarray(stiff))
    b_weights = _damping_weights(np.asarray(damp))
    K, B = np.zeros((n, N_JOINTS, N_JOINTS)), np.zeros((n, N_JOINTS, N_JOINTS))
    rows, work = np.zeros((8, N_JOINTS)), _NullWork()
    for i in range(n):
        rows[0:3], rows[4:7] = jacp[i], jacr[i]
        _fill_rows(rows, np.asarray(axis[i], dtype=float), None, work)
        mujoco.mju_sqrMatTD(K[i], rows, k_weights[i])
        mujoco.mju_sqrMatTD(B[i], rows, b_weights[i])
    return K, B


class _NullWork:
    """Scratch arrays for :func:`_fill_rows` (a refresh allocates nothing)."""

    def __init__(self) -> None:
        self.jac = np.zeros((6, N_JOINTS))  # [J_v; 0.1 J_w]
        self.gram = np.zeros((6, 6))
        self.dual = np.zeros(6)
        self.back = np.zeros(N_JOINTS)


def _fill_rows(
    rows: np.ndarray, axis: np.ndarray, previous: np.ndarray | None, work: _NullWork
) -> None:
    """Complete the eight rows of one arm each impedance is a weighted sum of squares of.

    ``rows`` comes with the handle's translation (rows 0-2) and rotation (4-6) Jacobians;
    this adds its translation along the unit shoulder-hand ``axis`` (row 3) and the
    self-motion (row 7): the unit null vector of the 6x7 Jacobian. With the last one
    given (``previous``), that is the last projected onto the new null space,
    ``p - J^T (J J^T)^-1 J p``: exact while ``J`` has full rank, a few MuJoCo calls on
    6x6 and 6x7 matrices where an SVD costs several times more, and continuous where the
    SVD's sign (and, at a singularity, its choice) can jump. Without one, or where the
    null space turned more than 60 deg since (the projection keeps under half of it), or
    at a singularity, it is the right singular vector of the smallest value.
    """
    mujoco.mju_mulMatTVec(rows[3], rows[0:3], axis)
    # Row scaling changes nothing while J has full rank; near a singularity the 0.1 m
    # keeps a turn of the wrist and a shift of the hand comparable.
    jac, null = work.jac, rows[7]
    jac[:3] = rows[0:3]
    np.multiply(rows[4:7], 0.1, out=jac[3:])
    if previous is not None:
        mujoco.mju_mulMatMatT(work.gram, jac, jac)
        if mujoco.mju_cholFactor(work.gram, _SINGULAR) == 6:
            mujoco.mju_mulMatVec(work.dual, jac, previous)
            mujoco.mju_cholSolve(work.dual, work.gram, work.dual)
            mujoco.mju_mulMatTVec(work.back, jac, work.dual)
            np.subtract(previous, work.back, out=null)
            if mujoco.mju_normalize(null) > 0.5:
                return
    null[:] = np.linalg.svd(jac)[2][-1]


# Smallest pivot of J J^T (m^2) taken as full rank: about a 0.1 mm reach per radian.
_SINGULAR = 1e-8


def _stiffness_weights(stiff: np.ndarray) -> np.ndarray:
    """Weights of the rows of :func:`_fill_rows` for ``K_q``, one row per arm:
    ``K_x = k_across I + (k_along - k_across) u u^T``, so ``J_v^T K_x J_v`` is
    ``k_across J_v^T J_v`` plus ``(k_along - k_across)`` times the axis row squared."""
    k_along, k_across, k_rot, k_null = np.maximum(np.atleast_2d(stiff), 0.0).T
    along = np.maximum(k_along - k_across, 0.0)
    return np.stack([k_across, k_across, k_across, along, k_rot, k_rot, k_rot, k_null], 1)


def _damping_weights(damp: np.ndarray) -> np.ndarray:
    """Weights of the rows of :func:`_fill_rows` for ``B_q`` (isotropic in
    translation, so the axis row has none)."""
    b_x, b_rot, b_null = np.maximum(np.atleast_2d(damp), 0.0).T
    return np.stack([b_x, b_x, b_x, 0 * b_x, b_rot, b_rot, b_rot, b_null], axis=1)


class HandImpedance:
    """Joint stiffness and damping of the hands on the leaders of one MuJoCo world, one
    7x7 pair per arm, recomputed from the handle Jacobians every ``period`` calls of
    :meth:`update`.

    ``handles`` are the body ids the hands hold (the grip points), ``dofs`` the leader
    joints' dof addresses (one row per arm), ``shoulders`` the shoulder positions in the
    world. ``stiff`` and ``damp`` give, per arm, the rows of :func:`hand_matrices`.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        handles: Sequence[int],
        dofs: np.ndarray,
        shoulders: np.ndarray,
        stiff: Sequence[Sequence[float]],
        damp: Sequence[Sequence[float]],
        period: int = 10,
    ) -> None:
        n = len(handles)
        self.stiff = np.asarray(stiff, dtype=float)
        self.damp = np.asarray(damp, dtype=float)
        self.dofs = np.asarray(dofs)
        if self.dofs.shape != (n, N_JOINTS) or self.stiff.shape != (n, 4):
            raise ValueError(f"need {n} rows of {N_JOINTS} dofs and of 4 stiffnesses")
        if self.damp.shape != (n, 3):
            raise ValueError(f"need {n} rows of 3 dampings, got shape {self.damp.shape}")
        if period < 1:
            raise ValueError(f"the Jacobian refresh period is >= 1 tick; got {period}")
        self.model, self.data = model, data
        self.handles = [int(h) for h in handles]
        self.shoulders = np.asarray(shoulders, dtype=float).reshape(n, 3)
        self.period = period
        self.K = np.zeros((n, N_JOINTS, N_JOINTS))
        self.B = np.zeros((n, N_JOINTS, N_JOINTS))
        # [K | -B]: the torque is this times the stacked (q_int - q, dq - dq_int), one
        # product a tick.
        self.law = np.zeros((n, N_JOINTS, 2 * N_JOINTS))
        if (self.stiff[:, 0] < self.stiff[:, 1]).any():
            raise ValueError("the stiffness along the shoulder-hand axis is the larger one")
        self._k_weights = _stiffness_weights(self.stiff)
        self._b_weights = _damping_weights(self.damp)
        self._rows = np.zeros((n, 8, N_JOINTS))
        self._jacp, self._jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
        self._axis = np.zeros((n, 3))
        self._work = _NullWork()
        self._refreshed = False  # the self-motion rows hold the last refresh's
        self._calls = 0

    @classmethod
    def on_leaders(
        cls,
        platform: SimPlatform,
        params: Sequence[OperatorParams],
        sides: Sequence[str] = SIDES,
        period: int = 10,
    ) -> HandImpedance:
        """Hands on the leaders of ``platform``: one per side in ``sides``, each with the
        impedance of its entry in ``params``."""
        if len(params) != len(sides):
            raise ValueError(f"need one operator per side {list(sides)}; got {len(params)}")
        lm = platform.leader_model
        shoulders = [lm.body(f"{s}_mount").pos + np.array(SHOULDER_OFFSET[s]) for s in sides]
        terms = [p.impedance() for p in params]
        return cls(
            lm,
            platform.leader_data,
            [platform.hand_bodies[SIDES.index(s)] for s in sides],
            np.stack([platform.dadr(lm, platform.leader_joints[s]) for s in sides]),
            np.array(shoulders),
            [stiff for stiff, _ in terms],
            [damp for _, damp in terms],
            period,
        )

    @property
    def null(self) -> np.ndarray:
        """Each leader's self-motion at the last refresh, unit rows (sign arbitrary)."""
        return self._rows[:, 7]

    def refresh(self) -> None:
        """Recompute every arm's ``K_q`` and ``B_q`` at the world's current pose."""
        m, d, jacp, jacr, axis = self.model, self.data, self._jacp, self._jacr, self._axis
        for i, body in enumerate(self.handles):
            rows = self._rows[i]
            mujoco.mj_jacBody(m, d, jacp, jacr, body)
            np.take(jacp, self.dofs[i], axis=1, out=rows[0:3])
            np.take(jacr, self.dofs[i], axis=1, out=rows[4:7])
            np.subtract(d.xpos[body], self.shoulders[i], out=axis[i])
            mujoco.mju_normalize3(axis[i])
            _fill_rows(rows, axis[i], rows[7] if self._refreshed else None, self._work)
            mujoco.mju_sqrMatTD(self.K[i], rows, self._k_weights[i])
            mujoco.mju_sqrMatTD(self.B[i], rows, self._b_weights[i])
        self.law[:, :, :N_JOINTS] = self.K
        np.negative(self.B, out=self.law[:, :, N_JOINTS:])
        self._refreshed = True

    def refresh_next(self) -> None:
        """Make the next :meth:`update` refresh (the pose may have changed a lot since)."""
        self._calls = 0

    def count_call(self) -> None:
        """Count a call of :meth:`update` that would not refresh, without making it (a
        batch in lockstep knows which ticks do: every ``period``-th)."""
        self._calls += 1

    def update(self) -> bool:
        """Refresh on the first call and every ``period`` calls after it; whether this
        call did (``K``, ``B`` and ``law`` are then new)."""
        fresh = self._calls % self.period == 0
        if fresh:
            self.refresh()
        self._calls += 1
        return fresh


class Stiffening:
    """Co-contraction under a persistent disturbance: a gain ``c`` on the hand's
    impedance that rises toward ``c_max`` while the hand has to push to hold its intent
    (its torque above ``threshold``, fully at twice that), and relaxes back to 1 after,
    with time constant ``tau`` (people stiffen against a disturbance and relax when it
    passes: Burdet et al. 2001, Franklin et al. 2007). The torque that balances a
    disturbance does not grow with the stiffness, so the gain cannot run away."""

    def __init__(self, c_max: np.ndarray, tau: np.ndarray, threshold: np.ndarray) -> None:
        self.c_max = np.asarray(c_max, dtype=float)
        self.tau = np.maximum(np.asarray(tau, dtype=float), 1e-3)
        self.threshold = np.maximum(np.asarray(threshold, dtype=float), 1e-6)
        self.gain = np.ones_like(self.c_max)

    def update(self, effort: np.ndarray, dt: float, floor: np.ndarray | None = None) -> np.ndarray:
        """Advance by ``dt`` with the hand's torque on the leader (Nm, its largest joint,
        one per arm) and, where given, a gain it holds at least (a push it expects); the
        gains."""
        drive = np.minimum(np.maximum(np.asarray(effort) / self.threshold - 1.0, 0.0), 1.0)
        target = 1.0 + (self.c_max - 1.0) * drive
        if floor is not None:
            target = np.maximum(target, floor)
        self.gain += np.minimum(dt / self.tau, 1.0) * (target - self.gain)
        return self.gain


class HandRows:
    """The servo-rate state of the hands of ``slots`` episodes, ``arms`` hands each, as
    arrays with a leading slot axis: a batch of episodes in lockstep
    (:mod:`teleguide.sim.lockstep`) steps every slot's impedance law with one call per
    operation, where each episode's :class:`Hands` keeps its rows (views) and does the
    planning, at 100 Hz, alone. A lone episode's hands have a store of one slot, and run
    the same code."""

    def __init__(self, slots: int, arms: int) -> None:
        shape = (slots, arms, N_JOINTS)
        self.previous, self.target, self.change = (np.zeros(shape) for _ in range(3))
        self.planned_velocity = np.zeros(shape)  # d/dt of the intention, rad/s
        self.torque_column = np.zeros((*shape, 1))
        self.torque = self.torque_column[..., 0]  # a view: the law writes it
        # (q_int - q, dq - dq_int) stacked: the column the law multiplies.
        self.state = np.zeros((slots, arms, 2 * N_JOINTS, 1))
        self.error = self.state[:, :, :N_JOINTS, 0]
        self.velocity = self.state[:, :, N_JOINTS:, 0]
        self.law = np.zeros((slots, arms, N_JOINTS, 2 * N_JOINTS))  # impedance x gain
        self.t_last = np.zeros(slots)  # s, when each slot's arms last planned
        self.period = 0.01  # s, the arms' intent period (the hands seated set it)
        self._s = np.zeros((slots, 1, 1))

    def drive(self, slots: slice | np.ndarray, t: np.ndarray, q_l: np.ndarray, dq_l: np.ndarray):
        """The impedance torque of ``slots`` (planned and with their law, by their
        :class:`Hands`), ``c (K_q (q_int - q_l) - B_q (dq_l - dq_int))``, at their times
        ``t`` (s, one per slot) and leader states (slot, arm, joint): the intention
        interpolated between the last two plans, then one product for all."""
        s = self._s[slots]
        np.subtract(t, self.t_last[slots], out=s[:, 0, 0])
        s /= self.period
        np.minimum(s, 1.0, out=s)
        intention = self.change[slots] * s
        intention += self.previous[slots]
        self.error[slots] = intention - q_l
        # The damping acts on the deviation from the planned motion, not on the motion:
        # a hand does not brake its own reach (the impedance is about the intended
        # trajectory, the motion itself is driven feed-forward: Shadmehr & Mussa-Ivaldi
        # 1994, Burdet et al. 2001).
        self.velocity[slots] = dq_l - self.planned_velocity[slots]
        self.torque_column[slots] = np.matmul(self.law[slots], self.state[slots])
        return self.torque[slots]


class Hands:
    """Both hands of one operator: each :class:`ArmOperator` plans its intention at
    ``intent_period`` (100 Hz); the servo-rate part, the intention interpolated in
    between and the hand's impedance on the leader, runs on all arms as rows of one
    array, in row ``slot`` of ``rows`` (a store of its own by default; a batch of
    episodes in lockstep shares one). ``impedance`` gives each hand's joint stiffness and
    damping on its leader (:class:`~teleguide.sim.hand.HandImpedance`); hands without a
    leader under them (a VR controller, the bare-hands method) need none.
    """

    def __init__(
        self,
        arms: list[ArmOperator],
        impedance: HandImpedance | None = None,
        rows: HandRows | None = None,
        slot: int = 0,
    ) -> None:
        if not arms or len({a.intent_period for a in arms}) != 1:
            raise ValueError("hands need at least one arm, all with one intent period")
        self.arms = arms
        self.impedance = impedance
        self.period = arms[0].intent_period
        n = len(arms)
        self.rows = rows if rows is not None else HandRows(1, n)
        if self.rows.torque.shape[1] != n:
            raise ValueError(f"hand rows of {self.rows.torque.shape[1]} arms; these have {n}")
        if rows is not None and rows.period != self.period:
            raise ValueError(f"hand rows plan every {rows.period} s; these arms {self.period} s")
        self.rows.period = self.period
        self.slot = slot
        r, self._one = self.rows, slice(slot, slot + 1)
        self._previous, self._target, self._change = (
            r.previous[slot],
            r.target[slot],
            r.change[slot],
        )
        self._planned_velocity = r.planned_velocity[slot]
        self._torque, self._law = r.torque[slot], r.law[slot]
        self._error, self._velocity = r.error[slot], r.velocity[slot]
        for array in (self._previous, self._target, self._change, self._planned_velocity):
            array[:] = 0.0
        self._torque[:] = 0.0
        r.t_last[slot] = 0.0
        self.stiffening = Stiffening(
            c_max=np.array([a.p.stiffening_max for a in arms]),
            tau=np.array([a.p.stiffening_time for a in arms]),
            threshold=np.array([a.p.yield_threshold for a in arms]),
        )
        self._reaction = np.array([max(a.p.haptic_reaction, 1e-3) for a in arms])
        self._felt = np.zeros(n)
        self._effort = np.zeros(n)  # the hand's torque (largest joint), as it feels it
        self._braced = np.array([a.p.contact_stiffening for a in arms])
        self._floor = np.ones(n)
        self._held = np.zeros((n, N_JOINTS))  # where the leaders hold the hands, at a plan
        self._push = np.zeros(n)
        self._travel = np.zeros((n, N_JOINTS))  # each arm's direction of travel, unit rows
        self._travel_peak = np.zeros(n)  # max |travel| per row
        self._planned = False
        self._on_leader = False  # the plans see where the leaders hold the hands
        self.started = False

    @property
    def _t_last(self) -> float:
        """When the arms last planned (they plan together), s."""
        return float(self.rows.t_last[self.slot])

    def start(self, q_l: np.ndarray) -> None:
        """Take hold of the leaders (or controllers) where they are, one row per arm."""
        for arm, q in zip(self.arms, q_l, strict=True):
            arm.start(q)
        self._held[:] = q_l
        self._torque[:] = 0.0
        self.started = True

    def take_hold(self, q_l: np.ndarray) -> None:
        """Take hold of the leaders afresh, after another person's hands held them: the
        plans start again from here, relaxed, and the impedance is recomputed at the next
        tick."""
        self.start(q_l)
        self._planned = False
        self._felt[:] = 0.0
        self._effort[:] = 0.0
        self.stiffening.gain[:] = 1.0
        if self.impedance is not None:
            self.impedance.refresh_next()

    def plan(self, t: float) -> None:
        """Each arm's plan, when ``intent_period`` has passed since the last (or none was
        made yet): the two plans the intention is interpolated between."""
        if not self.started:
            raise RuntimeError("start() the hands on the leaders first")
        if not self._planned or t - self._t_last >= self.period - 1e-9:
            self._previous[:] = self._target
            for i, arm in enumerate(self.arms):
                held = self._held[i] if self._on_leader else None
                self._target[i] = arm.update(t, float(self._felt[i]), held)
                self._travel[i] = arm.travel
            np.abs(self._travel).max(axis=1, out=self._travel_peak)
            if not self._planned:
                self._previous[:] = self._target
                self._planned = True
            np.subtract(self._target, self._previous, out=self._change)
            np.divide(self._change, self.period, out=self._planned_velocity)
            self.rows.t_last[self.slot] = t

    def intention(self, t: float) -> np.ndarray:
        """The intended leader angles at ``t``, one row per arm: each arm's plan at
        ``intent_period``, interpolated linearly in between (the hand's impedance acts
        every servo tick on a continuous intention)."""
        self.plan(t)
        s = min((t - self._t_last) / self.period, 1.0)
        out = self._change * s
        out += self._previous
        return out

    @property
    def planned_velocity(self) -> np.ndarray:
        """The rate of the intention between the last two plans, rad/s, one row per arm."""
        return self._planned_velocity

    @property
    def gain(self) -> np.ndarray:
        """Each hand's co-contraction gain on its impedance (1 relaxed, one per arm)."""
        return self.stiffening.gain

    def torque(self, t: float, q_l: np.ndarray, dq_l: np.ndarray) -> np.ndarray:
        """Joint torque of each hand on its leader, ``c (K_q (q_int - q_l) - B_q (dq_l -
        dq_int))``, one row per arm (the array is reused: copy it to keep it)."""
        self.prepare(t, q_l)
        return self.rows.drive(self._one, np.array([t]), q_l[None], dq_l[None])[0]

    def prepare(self, t: float, q_l: np.ndarray) -> None:
        """Everything of :meth:`torque` but the servo-rate product: the hand's feel of
        the last torque and its co-contraction (each plan period), the impedance law
        (when it or the gain changed) and the plans; :meth:`HandRows.drive` then gives
        the torque."""
        if self.impedance is None:
            raise RuntimeError("hands on leaders need an impedance (a HandImpedance)")
        if not self.started:
            self.start(q_l)
        self._on_leader = True
        # What a hand feels as resistance: the part of the torque it last had to apply
        # that pushes along its own direction of travel (moving a gravity-compensated
        # leader freely takes little), in the same per-joint peak as the torque itself,
        # smoothed over its reaction time. A push across its path or a pull along it
        # displaces the hand against its stiffness but does not block it.
        # (Without the plan's 1e-9 tolerance: a tick that rounds short skips this update,
        # as the calibrated operators always have.)
        if t - self._t_last >= self.period or not self._planned:
            np.einsum("ij,ij->i", self._torque, self._travel, out=self._push)
            np.maximum(self._push, 0.0, out=self._push)
            self._push *= self._travel_peak
            dt = t - self._t_last
            alpha = np.minimum(1.0, dt / self._reaction)
            self._felt += alpha * (self._push - self._felt)
            # Stiffening answers any push the hand must hold against, across its path too.
            self._effort += alpha * (np.abs(self._torque).max(axis=1) - self._effort)
            for i, arm in enumerate(self.arms):
                self._floor[i] = self._braced[i] if arm.expects_contact else 1.0
            self.stiffening.update(self._effort, dt, self._floor)
            self._held[:] = q_l
            replan = True
        else:
            replan = False
        if self.impedance.update() or replan:
            np.multiply(self.impedance.law, self.stiffening.gain[:, None, None], out=self._law)
        self.plan(t)
