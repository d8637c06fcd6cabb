"""Episodes in lockstep: a batch of simulated episodes stepped together in one process.

A lone episode pays its servo tick's Python and NumPy overhead (the session, the hands'
impedance, the method's law, the monitor's filter, the interfaces' bounds) on arrays of
two arms. Here ``B`` episodes are stepped together: every servo tick, each episode's two
MuJoCo worlds are read, stepped and written in a loop (they stay one ``MjData`` each),
and everything in between runs once for the batch, on arrays with a leading slot axis.
What runs at 100 Hz or slower (the operator's plans and eyes, the policy-rate frames,
the task's checks) stays each episode's own code, called for the slots whose turn it is.

**The same episode whatever the batch.** Every operation on the batch is elementwise, or
a reduction or product within one slot's rows, so slot ``b`` computes what a lone
episode computes, bit for bit (``tests/sim/test_lockstep.py`` compares every column).
Episodes end independently; a finished slot takes the next episode at the next tick.

Lockstep runs the leader methods (``passive``, ``gello``, ``factr``, and ``ours`` and its
ablations, whose guidance keeps its own policy tick and servo filter per slot), with or
without exploration torque, and without cameras or a watcher; the command-blending
baseline, the methods without leaders and other episodes are refused with
:class:`LockstepError` (run them alone, with :func:`teleguide.sim.rollout.run_episode`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import TypeVar

import numpy as np

from teleguide.arms import N_JOINTS, SIDES
from teleguide.errors import TeleguideError
from teleguide.sim.backend import (
    MAX_HAND_TORQUE,
    FollowerBuffers,
    LeaderBuffers,
    SimFollowerPair,
    SimLeaderPair,
    SimPlatform,
)
from teleguide.sim.episode import Episode
from teleguide.sim.hand import HandRows
from teleguide.sim.rollout import (
    TRIGGER_SQUEEZE,
    EpisodeArgs,
    EpisodeRun,
    build_platform,
    platform_key,
    squared_norms,
)
from teleguide.sim.tasks import get_task
from teleguide.teleop.gravity import GravityCompensation
from teleguide.teleop.methods import Exploring, Factr, Gello, Guided, TeleopMethod
from teleguide.teleop.registry import get_method
from teleguide.teleop.session import Frame, close_window, record_frame

# The leader laws a batch runs (exactly these classes: a subclass may change the law).
LOCKSTEP_LAWS = (TeleopMethod, Gello, Factr)
ARMS = len(SIDES)
# Episodes in lockstep by default. On this project's 2-core machine (docs/results/speed.md,
# "Episodes in lockstep") peg_insert ran 1.34 times as fast in batches of 4, 1.13-1.23 in
# batches of 8 and 1.31 in batches of 16; soybean_scoop, whose grains make its worlds the
# largest, 1.09 times in batches of 4 and 0.84 in batches of 8. Larger batches gain nothing
# within the machine's noise and crowd the core's caches.
DEFAULT_BATCH = 4


Job = TypeVar("Job")


class LockstepError(TeleguideError):
    """An episode a batch in lockstep cannot run (it names what it can)."""


@dataclass
class _Slot:
    """One episode in the batch: its run, its worlds' buffers and its clocks."""

    index: int  # the episode's position in the jobs given
    run: EpisodeRun
    robot: SimFollowerPair
    teleop: SimLeaderPair
    follower: FollowerBuffers
    leader: LeaderBuffers
    gravity: GravityCompensation | None
    guided: Guided | None
    explore: Exploring | None
    max_ticks: int = 0
    frame_views: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)


class Lockstep:
    """Up to ``batch`` episodes at once; :meth:`run` yields each as it finishes."""

    def __init__(self, batch: int) -> None:
        if batch < 1:
            raise LockstepError(f"a batch holds at least one episode; got {batch}")
        self.batch = batch
        self._platforms: list[dict[str, SimPlatform]] = [{} for _ in range(batch)]
        self.slots: list[_Slot | None] = [None] * batch
        self.hand_rows = HandRows(batch, ARMS)
        shape = (batch, ARMS, N_JOINTS)

        def zeros(*extra: int) -> np.ndarray:
            return np.zeros((batch, *extra))

        # Read every tick: the leaders and the followers (as the interfaces read them).
        self.q_l, self.dq_l = np.zeros(shape), np.zeros(shape)
        self.trigger, self.closure = zeros(ARMS), zeros(ARMS)
        self.q_f, self.dq_f, self.tau_ext = np.zeros(shape), np.zeros(shape), np.zeros(shape)
        self.contact = np.zeros(shape)
        self.finger_a, self.finger_b, self.grip = zeros(ARMS, 1), zeros(ARMS, 1), zeros(ARMS, 1)
        self.half_per_stroke, self.stroke = zeros(ARMS, 1), zeros(ARMS)
        self.travel = np.ones((batch, ARMS))  # rad; 1 in an empty slot, which reads 0
        # Each slot's servo ticks so far (its episode's clock).
        self.ticks = np.zeros(batch, dtype=int)
        # The hands on the leaders, and the sum over ticks of their squared torque.
        self.squeeze, self.hand, self.effort = zeros(ARMS), np.zeros(shape), zeros()
        self.observe_every, self.refresh_every = 1, 1  # ticks: the eyes', the impedance's
        # The monitor's torque estimate, its gain and each slot's peak share of a limit.
        self.estimate, self.ratio = np.zeros(shape), np.zeros(shape)
        self.estimate_gain, self.peak = zeros(1, 1), zeros()  # (B, 1, 1), (B,)
        self.joint_limit = np.ones((batch, 1, N_JOINTS))  # Nm, each slot's monitor's
        # The session: the follower command law and its commanded position.
        self.gain, self.offset = np.ones(shape), np.zeros(shape)
        self.lower, self.upper = np.zeros(shape), np.zeros(shape)
        self.q_des, self.q_cmd, self.velocity = np.zeros(shape), np.zeros(shape), np.zeros(shape)
        self.period_sum, self.period_ticks = np.zeros(shape), np.zeros(batch, dtype=int)
        self.tracking_gain = 0.0
        self.servo_dt, self.servo_per_policy = 0.0, 0
        # The servo window of the precursors (rows: contact torques, tracking errors).
        self.reading = zeros(2 * ARMS, N_JOINTS)
        self.window_peak, self.window_squares = zeros(2 * ARMS, N_JOINTS), zeros(2 * ARMS, N_JOINTS)
        self.window_ticks = np.zeros(batch, dtype=int)
        # The leader law: gravity compensation, FACTR's filtered contact torque, exploration.
        self.torque = np.zeros(shape)
        self.filtered, self.shrunk = np.zeros(shape), np.zeros(shape)
        self.factr: Factr | None = None
        self.explore_torque, self.noise = np.zeros(shape), np.zeros(shape)
        self.explore_bound = zeros(1, 1)  # Nm, each slot's clip (0 without exploration)
        # The commands after their bounds.
        self.sent, self.rendered = np.zeros(shape), np.zeros(shape)
        self.vmin, self.vmax = np.zeros(shape), np.zeros(shape)
        self.tau_min, self.tau_max = np.zeros(shape), np.zeros(shape)
        self.held_grip = zeros(ARMS)
        self._scratch = np.zeros(shape)
        self._law: str | None = None  # the leader law's name, one per batch

    # -- seating episodes ---------------------------------------------------------------

    def _platform(self, b: int, args: EpisodeArgs) -> SimPlatform:
        """Slot ``b``'s compiled worlds for the task of ``args`` (compiled once per slot)."""
        key = platform_key(args.task, args.scene)
        platforms = self._platforms[b]
        if key not in platforms:
            platforms[key] = build_platform(get_task(args.task, args.scene), args.scene)
        return platforms[key]

    def seat(self, b: int, index: int, args: EpisodeArgs) -> None:
        """Start episode ``index`` (``args``) in slot ``b``."""
        check_lockstep(args)
        run = args.build(self._platform(b, args), self.hand_rows, b)
        session = run.session
        method = session.method
        explore = method if isinstance(method, Exploring) else None
        law = explore.base if explore is not None else method
        guided = law if isinstance(law, Guided) else None  # not Blend: check_lockstep
        if guided is not None:
            law = guided.base
        if type(law) not in LOCKSTEP_LAWS:
            names = ", ".join(c.__name__ for c in LOCKSTEP_LAWS)
            raise LockstepError(f"lockstep runs the leader laws {names}; got {type(law).__name__}")
        if self._law is not None and law.name != self._law:
            raise LockstepError(f"one leader law per batch: {self._law}, then {law.name}")
        self._law = law.name
        robot, teleop = session.robot, session.teleop
        if not isinstance(robot, SimFollowerPair) or not isinstance(teleop, SimLeaderPair):
            raise LockstepError("lockstep runs the simulated followers under leaders")
        follower, leader = robot.buffers(), teleop.buffers()
        gravity = law.gravity if isinstance(law, Gello) else None
        slot = _Slot(index, run, robot, teleop, follower, leader, gravity, guided, explore)
        slot.max_ticks = round(run.duration / session.config.servo_dt)
        self._constants(b, run, follower, leader, law)
        self._clear(b)
        if explore is not None:
            explore.torque = self.explore_torque[b]  # its torque is its slot's row
        slot.frame_views = self._frame_views(b, robot, teleop)
        self.slots[b] = slot

    def _constants(
        self, b: int, run: EpisodeRun, follower: FollowerBuffers, leader: LeaderBuffers, law
    ) -> None:
        """Slot ``b``'s limits and gains, and the batch's rates (one for all)."""
        session = run.session
        config = session.config
        if self.servo_dt and (config.servo_dt, config.servo_per_policy) != (
            self.servo_dt,
            self.servo_per_policy,
        ):
            raise LockstepError("one servo and policy rate per batch")
        self.servo_dt, self.servo_per_policy = config.servo_dt, config.servo_per_policy
        self.tracking_gain = config.tracking_gain
        couplings = [session.couplings[s] for s in SIDES]
        for i, c in enumerate(couplings):
            self.gain[b, i] = c.gain
            self.offset[b, i] = np.asarray(c.offsets, dtype=float)
            self.lower[b, i], self.upper[b, i] = c.follower_range
        self.half_per_stroke[b] = follower.half_per_stroke
        self.stroke[b] = follower.stroke
        self.vmin[b], self.vmax[b] = follower.vmin, follower.vmax
        self.travel[b] = leader.travel
        self.tau_min[b], self.tau_max[b] = leader.tau_min, leader.tau_max
        self.joint_limit[b] = run.monitor.joint_limit
        explore = session.method if isinstance(session.method, Exploring) else None
        self.explore_bound[b] = explore.bound if explore is not None else 0.0
        if isinstance(law, Factr) and self.factr is not None and law.config != self.factr.config:
            raise LockstepError("one force-feedback setting per batch")
        self.factr = law if isinstance(law, Factr) else None
        impedance = run.hands.impedance
        assert impedance is not None  # hands on leaders have one
        self.observe_every, self.refresh_every = run.observe_every, impedance.period

    def _clear(self, b: int) -> None:
        """Slot ``b``'s running state, as a new session, monitor and law start it."""
        for array in (self.estimate, self.period_sum, self.window_peak, self.window_squares):
            array[b] = 0.0
        for array in (self.filtered, self.explore_torque, self.torque, self.held_grip):
            array[b] = 0.0
        self.estimate_gain[b], self.peak[b], self.effort[b] = 1.0, 0.0, 0.0
        self.period_ticks[b] = self.window_ticks[b] = self.ticks[b] = 0

    def _frame_views(
        self, b: int, robot: SimFollowerPair, teleop: SimLeaderPair
    ) -> dict[str, dict[str, np.ndarray]]:
        """Slot ``b``'s rows as the session's frames name them (views; a frame copies)."""
        leader, follower, command, torque = {}, {}, {}, {}
        for i, s in enumerate(SIDES):
            leader[f"{s}_joint.pos"] = self.q_l[b, i]
            leader[f"{s}_joint.vel"] = self.dq_l[b, i]
            leader[f"{s}_gripper.pos"] = self.closure[b, i : i + 1]
            follower[f"{s}_joint.pos"] = self.q_f[b, i]
            follower[f"{s}_joint.vel"] = self.dq_f[b, i]
            follower[f"{s}_joint.tau_ext"] = self.tau_ext[b, i]
            follower[f"{s}_gripper.pos"] = self.grip[b, i]
            torque[f"{s}_joint.effort"] = self.torque[b, i]
        rows = {f"{s}_joint.vel": self.velocity[b, i] for i, s in enumerate(SIDES)}
        grips = {f"{s}_gripper.pos": self.closure[b, i : i + 1] for i, s in enumerate(SIDES)}
        for key in robot.action_features:  # the session's command, in its order
            command[key] = rows[key] if key in rows else grips[key]
        if list(torque) != list(teleop.feedback_features):
            raise LockstepError(f"leader feedback {list(teleop.feedback_features)} unexpected")
        return {"leader": leader, "follower": follower, "command": command, "torque": torque}

    # -- running ------------------------------------------------------------------------

    def run(self, jobs: Iterable[EpisodeArgs]) -> Iterator[tuple[int, Episode]]:
        """Run ``jobs`` (episode ``i`` is the ``i``-th), ``batch`` at a time; yields
        ``(i, episode)`` in the order they finish."""
        pending = iter(enumerate(jobs))
        for b in range(self.batch):
            self._refill(b, pending)
        while any(slot is not None for slot in self.slots):
            for b in self.tick():
                slot = self.slots[b]
                assert slot is not None
                yield slot.index, self._finish(b)
                self._refill(b, pending)

    def _refill(self, b: int, pending: Iterator[tuple[int, EpisodeArgs]]) -> None:
        job = next(pending, None)
        if job is None:
            self.slots[b] = None
            self._idle(b)
        else:
            self.seat(b, *job)

    def _idle(self, b: int) -> None:
        """An empty slot: rows that compute zeros (finite, so no bound trips on them)."""
        for array in (self.q_l, self.dq_l, self.q_f, self.dq_f, self.contact, self.q_cmd):
            array[b] = 0.0
        self.trigger[b] = 0.0
        self.finger_a[b] = self.finger_b[b] = 0.0
        self.hand_rows.law[b] = 0.0
        self._clear(b)

    def _finish(self, b: int) -> Episode:
        slot = self.slots[b]
        assert slot is not None
        self._close_period(b, slot)
        session = slot.run.session
        session.ticks = int(self.ticks[b])
        session.t = session.ticks * self.servo_dt
        slot.run.effort = float(self.effort[b])
        return slot.run.finish()

    def tick(self) -> list[int]:
        """One servo tick of every seated slot; the slots whose episode ended."""
        slots = [(b, s) for b, s in enumerate(self.slots) if s is not None]
        self._read(slots)
        t = self.ticks * self.servo_dt
        self._hands(slots, t)
        self._safety(slots, t)
        self._command(slots)
        self._leader_law(slots)
        self._watch()
        frames = self._frames(slots, t)
        self.period_sum += self.velocity
        self.period_ticks += 1
        self._send(slots)
        for _, slot in slots:
            slot.run.platform.step()
        self.ticks += 1
        ended = []
        for b, slot in slots:
            frame = frames.get(b)
            ends = frame is not None and slot.run.policy_hook(frame)
            if ends or self.ticks[b] >= slot.max_ticks:
                ended.append(b)
        return ended

    def _read(self, slots: list[tuple[int, _Slot]]) -> None:
        """Both worlds of every slot, as ``get_action`` and ``get_observation`` read them."""
        for b, slot in slots:
            leader, follower = slot.leader, slot.follower
            self.q_l[b] = leader.qpos
            self.dq_l[b] = leader.qvel
            self.trigger[b] = leader.trigger
            self.q_f[b] = follower.qpos
            self.dq_f[b] = follower.qvel
            self.contact[b] = follower.contact
            self.finger_a[b] = follower.finger_a
            self.finger_b[b] = follower.finger_b
        np.divide(self.trigger, self.travel, out=self.closure)
        np.minimum(self.closure, 1.0, out=self.closure)
        np.maximum(self.closure, 0.0, out=self.closure)
        np.negative(self.contact, out=self.tau_ext)
        np.add(self.finger_a, self.finger_b, out=self.grip)
        self.grip *= self.half_per_stroke

    def _hands(self, slots: list[tuple[int, _Slot]], t: np.ndarray) -> None:
        """The operators look and plan (their own code, at the ticks it has work: a
        look, a plan or a refresh of the impedance); the hands' torque on the leaders, for
        all slots at once, bounded as the leaders bound it."""
        rows, squeeze, ticks = self.hand_rows, self.squeeze, self.ticks
        looks = ticks % self.observe_every == 0
        # What Hands.prepare would do nothing but count at: no plan due (its tolerance
        # included), no refresh, not the first tick.
        plans = (t - rows.t_last >= rows.period - 1e-9) | (ticks % self.refresh_every == 0)
        for b, slot in slots:
            run = slot.run
            if looks[b]:
                run.look(float(t[b]))
            else:
                run.ticks += 1
            hands = run.hands
            if plans[b]:
                hands.prepare(float(t[b]), self.q_l[b])
                for i, arm in enumerate(hands.arms):
                    squeeze[b, i] = TRIGGER_SQUEEZE * arm.grip
            else:
                assert hands.impedance is not None
                hands.impedance.count_call()
        tau = rows.drive(slice(None), t, self.q_l, self.dq_l)
        self.effort += squared_norms(tau)
        hand = self.hand
        if not np.isfinite(np.vdot(tau, tau)):
            tau = np.where(np.isfinite(tau), tau, 0.0)
        np.minimum(tau, MAX_HAND_TORQUE, out=hand)
        np.maximum(hand, -MAX_HAND_TORQUE, out=hand)
        squeezed = np.clip(np.where(np.isfinite(squeeze), squeeze, 0.0), -1.0, 1.0)
        for b, slot in slots:
            slot.leader.hand[...] = hand[b]
            slot.leader.squeeze[...] = squeezed[b]

    def _safety(self, slots: list[tuple[int, _Slot]], t: np.ndarray) -> None:
        """The monitor's filtered torque estimate, for all slots; each slot's monitor
        judges where its estimate reached a new peak or the force check's level."""
        for b, slot in slots:
            if self.ticks[b] < 2:  # the filter's gain comes from the first two ticks
                self.estimate_gain[b] = slot.run.monitor.filter_gain(float(t[b]))
        ratio = self.ratio
        np.subtract(self.tau_ext, self.estimate, out=ratio)
        ratio *= self.estimate_gain
        self.estimate += ratio
        np.abs(self.estimate, out=ratio)
        ratio /= self.joint_limit
        worst = ratio.reshape(self.batch, -1).max(axis=1)
        for k in np.flatnonzero((worst > self.peak) | (worst > 0.2)).tolist():
            seated = self.slots[k]
            if seated is None:
                continue
            monitor = seated.run.monitor
            if monitor.outcome is None:
                data = seated.run.platform.data
                monitor.judge_safety(float(t[k]), self.estimate[k], float(worst[k]), data)
                self.peak[k] = monitor.peak_torque

    def _command(self, slots: list[tuple[int, _Slot]]) -> None:
        """The follower velocity command that tracks each leader through S."""
        for b in np.flatnonzero(self.ticks == 0).tolist():  # first tick: where the follower is
            self.q_cmd[b] = self.q_f[b]
        q_des = self.q_des
        np.multiply(self.gain, self.q_l, out=q_des)
        q_des += self.offset
        np.maximum(q_des, self.lower, out=q_des)
        np.minimum(q_des, self.upper, out=q_des)
        v = self.velocity
        np.subtract(q_des, self.q_cmd, out=v)
        v *= self.tracking_gain
        v += self.gain * self.dq_l

    def _leader_law(self, slots: list[tuple[int, _Slot]]) -> None:
        """The method's torque on the leaders: gravity compensation (each slot's leader
        model), FACTR's filtered, dead-banded contact torque, the guidance and the
        exploration torque, as :mod:`teleguide.teleop.methods` computes them."""
        torque = self.torque
        for b, slot in slots:
            if slot.gravity is None:
                torque[b] = 0.0
            else:
                torque[b] = slot.gravity.update_rows(self.q_l[b])
        factr = self.factr
        if factr is not None:
            config, raw, shrunk = factr.config, self._scratch, self.shrunk
            np.subtract(self.tau_ext, self.filtered, out=raw)
            raw *= factr.alpha
            self.filtered += raw
            db = config.deadband
            np.minimum(self.filtered, db, out=raw)
            np.maximum(raw, -db, out=raw)
            np.subtract(self.filtered, raw, out=shrunk)
            if np.count_nonzero(shrunk):
                # Only the arms in contact change: the others keep their torque exactly.
                touching = np.count_nonzero(shrunk, axis=2)[:, :, None] > 0
                torque -= np.where(touching, config.k_ff * (self.gain * shrunk), 0.0)
                if config.contact_damping:
                    torque -= np.where(touching, config.contact_damping * self.dq_l, 0.0)
        for b, slot in slots:  # the guidance, each slot's own filters and bounds
            if slot.guided is not None:
                guidance = slot.guided.servo_torque(slot.frame_views["leader"])
                for i, side in enumerate(SIDES):
                    torque[b, i] += guidance[side]
        explorers = [(b, slot.explore) for b, slot in slots if slot.explore is not None]
        if explorers:
            noise = self.noise
            for b, explore in explorers:
                explore.rng.standard_normal(out=noise[b])
                noise[b] *= explore.gain
                explore.torque *= 1.0 - explore.alpha
                explore.torque += noise[b]
            bound = self.explore_bound
            np.maximum(self.explore_torque, -bound, out=self.explore_torque)
            np.minimum(self.explore_torque, bound, out=self.explore_torque)
            torque += self.explore_torque

    def _watch(self) -> None:
        """This tick's contact torques and tracking errors, into each slot's window."""
        r = self.reading
        r[:, :ARMS] = self.tau_ext
        np.subtract(self.q_f, self.q_des, out=r[:, ARMS:])
        np.maximum(self.window_peak, np.abs(r), out=self.window_peak)
        self.window_squares += r * r
        self.window_ticks += 1

    def _frames(self, slots: list[tuple[int, _Slot]], t: np.ndarray) -> dict[int, Frame]:
        """The frames of the slots at a policy tick, as the session records them."""
        frames = {}
        for b, slot in slots:
            if self.ticks[b] % self.servo_per_policy:
                continue
            self._close_period(b, slot)
            views = slot.frame_views
            precursors = close_window(
                self.window_peak[b], self.window_squares[b], int(self.window_ticks[b])
            )
            frame = record_frame(
                float(t[b]),
                views["leader"],
                views["follower"],
                views["command"],
                views["torque"],
                precursors,
            )
            self.window_ticks[b] = 0
            slot.run.session.frames.append(frame)
            frames[b] = frame
        return frames

    def _close_period(self, b: int, slot: _Slot) -> None:
        """Store the mean velocity command of the period slot ``b``'s last frame opened."""
        frames = slot.run.session.frames
        if frames and self.period_ticks[b]:
            command = frames[-1].command
            for i, s in enumerate(SIDES):
                np.divide(
                    self.period_sum[b, i], self.period_ticks[b], out=command[f"{s}_joint.vel"]
                )
        self.period_sum[b] = 0.0
        self.period_ticks[b] = 0

    def _send(self, slots: list[tuple[int, _Slot]]) -> None:
        """The commands to the followers and the torques to the leaders, bounded as the
        interfaces bound them (a non-finite entry a stop, counted as the interfaces
        count it), and the commanded positions advanced."""
        asked = self._scratch
        asked[...] = self.velocity
        for slot, count in _rejected(asked, slots):
            slot.robot.rejected_commands += count
        np.minimum(asked, self.vmax, out=self.sent)
        np.maximum(self.sent, self.vmin, out=self.sent)
        grip = self.closure
        if not np.isfinite(grip).all():  # hold the last gripper command
            for slot, count in _rejected(grip.copy(), slots):
                slot.robot.rejected_commands += count
            grip = np.where(np.isfinite(grip), grip, self.held_grip)
        np.clip(grip, 0.0, 1.0, out=self.held_grip)
        fingers = self.held_grip * self.stroke
        self.q_cmd += self.sent * self.servo_dt
        asked[...] = self.torque
        for slot, count in _rejected(asked, slots):
            slot.teleop.rejected_feedback += count
        np.minimum(asked, self.tau_max, out=self.rendered)
        np.maximum(self.rendered, self.tau_min, out=self.rendered)
        for b, slot in slots:
            follower = slot.follower
            follower.servo[...] = self.sent[b]
            follower.damper[...] = self.sent[b]
            follower.fingers[...] = fingers[b][:, None]
            slot.leader.motor[...] = self.rendered[b]


def _rejected(asked: np.ndarray, slots: list[tuple[int, _Slot]]) -> list[tuple[_Slot, int]]:
    """The slots with non-finite entries in ``asked`` and how many, which become 0 (a
    stop), as the interfaces' bounds replace them."""
    if np.isfinite(np.vdot(asked, asked)):
        return []
    bad = ~np.isfinite(asked)
    asked[bad] = 0.0
    counts = bad.reshape(len(bad), -1).sum(axis=1)
    return [(slot, int(counts[b])) for b, slot in slots if counts[b]]


def check_lockstep(args: EpisodeArgs) -> None:
    """Refuse an episode lockstep cannot run, naming what it runs."""
    spec = get_method(args.method)
    supported = "the leader methods but command blending (passive, gello, factr, ours, ...)"
    if spec.leader is None or spec.assist == "blend":
        raise LockstepError(f"lockstep runs {supported}; {args.method!r} is not one")
    if args.cameras.cameras:
        raise LockstepError("lockstep renders no cameras; run episodes with cameras alone")
    if args.intervention is not None:
        raise LockstepError("lockstep runs no watcher; run watched episodes alone")


def episodes_together(args: EpisodeArgs, batch: int | None = None) -> int:
    """How many episodes like ``args`` run in lockstep: ``batch`` (>= 1; above 1 refused,
    as a :class:`LockstepError`, where lockstep cannot run them), or by default
    :data:`DEFAULT_BATCH` where it can and 1 where it cannot."""
    if batch is not None:
        if batch < 1:
            raise LockstepError(f"batch must be >= 1 episode; got {batch}")
        if batch > 1:
            check_lockstep(args)
        return batch
    try:
        check_lockstep(args)
    except LockstepError:
        return 1
    return DEFAULT_BATCH


def split_batches(jobs: Sequence[Job], batch: int, workers: int) -> list[tuple[Job, ...]]:
    """``jobs`` in order, cut into runs of at most ``batch`` for ``workers`` processes: as
    few runs as the batch allows, but no fewer than the workers (where there are jobs
    enough), and of sizes within one of each other, so that no worker waits on another's
    longer batch."""
    if not jobs:
        return []
    runs = max(math.ceil(len(jobs) / batch), min(workers, len(jobs)))
    size, extra = divmod(len(jobs), runs)
    out, start = [], 0
    for k in range(runs):
        end = start + size + (k < extra)
        out.append(tuple(jobs[start:end]))
        start = end
    return out


def lockstep_episodes(jobs: Iterable[EpisodeArgs], batch: int) -> Iterator[tuple[int, Episode]]:
    """``(i, episode)`` for the ``i``-th of ``jobs``, run ``batch`` at a time in lockstep,
    in the order they finish (each the same as :func:`~teleguide.sim.rollout.run_episode`
    gives for its arguments)."""
    yield from Lockstep(batch).run(jobs)
