"""Simulated human operators: imperfect, but never a coin flip on the outcome.

An operator holds a leader through the impedance of a human hand at its handle
(:mod:`teleguide.sim.hand`): stiff along the shoulder-hand line, soft at the wrist,
nearly free in the leader's self-motion, so torques rendered on the leader really move
the hand, and move it where a person's would give. The intended angles ``q_int`` follow
a script of tool waypoints relative to *perceived* object positions (per-episode bias,
per-step noise, reaction delay), timed by minimum jerk at the operator's speed, solved
by damped-least-squares IK on the follower and mapped through ``S^-1``. A tremor in the
8-12 Hz band rides on top. In careful segments it goes as fast as it sees it can be
accurate (:mod:`teleguide.sim.pace`), and slows into a contact it feels; a step it sees
it missed in a way it can undo (:class:`teleguide.sim.script.Retry`) it backs off from
and tries again, up to its skill's number of attempts. The operator sees only what a
person would: leader state and delayed, noisy object poses and its own tool; nothing
here knows which teleoperation method runs.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace
from typing import Any

import mujoco
import numpy as np

from teleguide.arms import N_JOINTS
from teleguide.errors import check_name
from teleguide.robot.coupling import JointCoupling
from teleguide.robot.kinematics import ArmKinematics
from teleguide.sim.pace import CarefulPace
from teleguide.sim.script import Waypoint, min_jerk


@dataclass(frozen=True)
class OperatorParams:
    """One operator. Units: N/m, N s/m, Nm/rad, Nm s/rad, kg, m/s, s, m, rad.

    The hand's impedance at the handle (fields ``hand_*``, ``wrist_*``, ``posture_*``):

    - ``hand_stiffness``: endpoint stiffness along the shoulder-hand line, the stiff axis;
      ``hand_anisotropy`` is its ratio to the stiffness across it. A relaxed arm is
      70-250 N/m and 2-4x anisotropic with that orientation (Mussa-Ivaldi, Hogan & Bizzi
      1985; the joint stiffness of Shadmehr & Mussa-Ivaldi 1994 maps to about 70 and
      250 N/m); a stylus grip averages 170 N/m, 63-533 (Fu & Cavusoglu 2012). Novices
      co-contract more, so their presets are stiffer.
    - ``hand_damping``: endpoint damping, 11 N s/m on average, 3.7-27.6 (Fu & Cavusoglu
      2012).
    - ``hand_mass``: the hand's mass carried at the handle, about 0.21 kg (Fu & Cavusoglu
      2012); its weight is the person's to hold, never the leader's.
    - ``wrist_stiffness``: passive wrist stiffness, about 1.3-1.7 Nm/rad (Formica et al.
      2012), raised by co-contraction (a grip at 10% of maximum raises it about 36%:
      Holmes et al. 2015). ``wrist_damping``: about 0.03-0.04 Nm s/rad (Charles & Hogan
      2011; Falzarano et al. 2021 measure the same order).
    - ``posture_stiffness`` and ``posture_damping``: a soft preference for the intended
      elbow in the leader's self-motion, which a grasp does not constrain (why FACTR
      resolves that redundancy in software); an order of magnitude below the tens of
      Nm/rad the hand presents at the shoulder joints.
    - ``stiffening_max`` and ``stiffening_time``: co-contraction under a disturbance that
      persistently opposes the intent (the hand's torque beyond ``yield_threshold``), up to
      about 2x with a time constant of 0.2-0.5 s (Burdet et al. 2001; Franklin et al.
      2007), relaxing after. ``contact_stiffening``: the same co-contraction braced for
      ahead, while the hand holds or pushes where it expects contact (pressing a box down,
      turning a lid round its hinge, pulling a cap): people co-contract before a contact
      they anticipate, not only after it disturbs them (Lacquaniti & Maioli 1989).
    - ``cue_yield`` (1/s): the share per second of a felt displacement, not opposed to the
      hand's own travel, that it adopts as its new intent instead of pulling back (people
      read haptic force as a cue: Takagi et al. 2017). How much they do is unknown: it is a
      knob for sensitivity studies, 0 in every preset.

    Pace and persistence (:mod:`teleguide.sim.pace`):

    - ``pace_reference``: the per-axis uncertainty of its own tool, as it sees it, at
      which careful segments (``speed_scale`` < 1) run at the script's speed; about the
      finest tolerance here (2 mm of peg clearance behind a 4 mm chamfer). Seeing more
      jitter or lag slows it, seeing less speeds it up, within ``pace_min`` and
      ``pace_max`` (movement time grows with endpoint uncertainty over tolerance: Fitts
      1954, Meyer et al. 1988; and with display lag: MacKenzie & Ware 1993). Novices
      keep a narrower, slower range. ``pace_time``: how fast its estimates follow.
    - ``contact_feel``: felt resistance (Nm) it notices as contact, about half the
      resistance at which it stops pressing; ``contact_slowdown``: the pace it keeps for
      the rest of a careful segment once it has felt contact (a guarded move).
    - ``give_up_time``: how long it stays blocked before it judges the attempt missed;
      ``max_attempts``: attempts at a recoverable step (a peg on the rim, a cup set down
      off target) before it gives the episode up.

    ``sample_operator`` jitters the fields in the order they are declared: a new field
    goes at the end, so that the draws of the others stay what they were.
    """

    skill: str = "expert"
    hand_stiffness: float = 300.0  # N/m along the shoulder-hand line (see above)
    hand_damping: float = 8.0  # N s/m
    speed: float = 0.15  # tool speed used to time each segment
    reaction_delay: float = 0.15  # perception-to-action delay
    bias_std: float = 0.0015  # per-episode misjudgement of object position, per axis
    depth_bias_std: float = 0.0025  # extra misjudgement along the line of sight (x)
    noise_std: float = 0.001  # per-look perception noise
    tremor: float = 0.0008  # rad, amplitude of the 8-12 Hz physiological tremor
    grasp_timing_std: float = 0.05  # s, error in when the trigger is squeezed
    correction_rate: float = 2.0  # 1/s, how fast a seen error is corrected
    look_period: float = 0.2  # s between visual updates of the target
    # Nm of felt resistance at which the hand stops pressing on: about 1 N at the handle,
    # well above what people can feel there, for an expert.
    yield_threshold: float = 0.2
    haptic_reaction: float = 0.10  # s, touch is felt faster than sight is acted on
    back_off: float = 0.5  # how fast (relative to its pace) it backs off under resistance
    hand_anisotropy: float = 2.0  # stiffness along the shoulder-hand line / across it
    hand_mass: float = 0.21  # kg
    wrist_stiffness: float = 2.5  # Nm/rad: passive 1.5, raised by the grip on the handle
    wrist_damping: float = 0.03  # Nm s/rad
    posture_stiffness: float = 1.0  # Nm/rad, in the leader's self-motion only
    posture_damping: float = 0.1  # Nm s/rad
    stiffening_max: float = 2.0  # x the impedance under a persistent disturbance
    stiffening_time: float = 0.3  # s
    contact_stiffening: float = 2.0  # x the impedance where the script expects a push
    cue_yield: float = 0.0  # 1/s
    pace_reference: float = 0.003  # m
    pace_min: float = 0.6
    pace_max: float = 1.2
    pace_time: float = 0.4  # s
    contact_feel: float = 0.1  # Nm
    contact_slowdown: float = 0.6
    give_up_time: float = 0.6  # s
    max_attempts: int = 3  # not jittered: a whole number

    def impedance(self) -> tuple[tuple[float, float, float, float], tuple[float, float, float]]:
        """The stiffness and damping terms of :func:`teleguide.sim.hand.hand_matrices`."""
        across = self.hand_stiffness / max(self.hand_anisotropy, 1.0)
        stiff = (self.hand_stiffness, across, self.wrist_stiffness, self.posture_stiffness)
        return stiff, (self.hand_damping, self.wrist_damping, self.posture_damping)


SKILLS: dict[str, OperatorParams] = {
    "expert": OperatorParams(),
    "intermediate": OperatorParams(
        skill="intermediate",
        hand_stiffness=550.0,
        hand_damping=10.0,
        wrist_stiffness=3.2,
        posture_stiffness=1.5,
        yield_threshold=0.3,
        haptic_reaction=0.12,
        speed=0.12,
        reaction_delay=0.25,
        bias_std=0.0035,
        depth_bias_std=0.005,
        noise_std=0.0018,
        tremor=0.0015,
        grasp_timing_std=0.12,
        correction_rate=1.2,
        pace_min=0.5,
        pace_max=1.1,
        contact_feel=0.15,
        give_up_time=0.8,
    ),
    "novice": OperatorParams(
        skill="novice",
        hand_stiffness=900.0,
        hand_damping=12.0,
        wrist_stiffness=4.0,
        posture_stiffness=2.0,
        yield_threshold=0.45,
        haptic_reaction=0.15,
        speed=0.10,
        reaction_delay=0.35,
        bias_std=0.004,
        depth_bias_std=0.0055,
        noise_std=0.0025,
        tremor=0.0025,
        grasp_timing_std=0.25,
        correction_rate=0.6,
        pace_min=0.4,
        pace_max=1.0,
        contact_feel=0.22,
        give_up_time=1.0,
        max_attempts=2,
    ),
}


def sample_operator(skill: str, seed: int, spread: float = 0.2) -> OperatorParams:
    """An operator of ``skill`` (or ``"mixed"``: a skill drawn by seed), with every
    parameter jittered by up to ``spread`` (relative) around the preset."""
    rng = np.random.default_rng(seed)
    if skill == "mixed":
        skill = str(rng.choice(list(SKILLS)))
    check_name("skill", skill, SKILLS)
    base = SKILLS[skill]
    # Any: mypy checks a ``**`` dict's values against every field, ``skill`` (a str)
    # included, though this one holds only the float fields.
    jitter: dict[str, Any] = {
        name: float(getattr(base, name) * rng.uniform(1 - spread, 1 + spread))
        for name in OperatorParams.__dataclass_fields__
        if isinstance(getattr(base, name), float)
    }
    return replace(base, **jitter)


class ArmOperator:
    """One hand on one leader (or on a VR controller), following a waypoint script."""

    def __init__(
        self,
        params: OperatorParams,
        script: list[Waypoint],
        coupling: JointCoupling,
        kinematics: ArmKinematics,
        base_pos: np.ndarray,
        tool_rot: np.ndarray,
        rng: np.random.Generator,
        progress: dict[str, int] | None = None,
        side: str = "left",
    ) -> None:
        self.p, self.script, self.S, self.kin = params, script, coupling, kinematics
        self.base_pos = np.asarray(base_pos, dtype=float)
        self.tool_rot = tool_rot
        self.rng = rng
        self.side = side
        self.progress = progress if progress is not None else {}
        self.progress[side] = -1
        self.bias = self._draw_bias()
        # Tremor: a few sinusoids in 8-12 Hz with random phases, summed per joint.
        self._tremor_f = rng.uniform(8, 12, size=(3, N_JOINTS))
        self._tremor_phase = rng.uniform(0, 2 * np.pi, size=(3, N_JOINTS))
        self._tremor_w = 2 * np.pi * self._tremor_f  # rad/s
        self._tremor_gain = params.tremor / math.sqrt(3)  # three sinusoids, one RMS
        self._grip_shift = rng.normal(0, params.grasp_timing_std, len(script))
        # (time, what it saw, its own tool's seen error or None), oldest first
        self._seen: deque[tuple[float, dict[str, np.ndarray], np.ndarray | None]] = deque()
        self.index = -1  # current waypoint; -1 before the first
        self.done = False
        self.grip = 0.0
        self.q_int: np.ndarray | None = None
        self.intent_period = 0.01  # s
        self._seg_goal_q: np.ndarray | None = None
        self._path = np.zeros((1, N_JOINTS))
        self._goal_shift = np.zeros(N_JOINTS)
        self._adopted = np.zeros(N_JOINTS)  # felt displacement taken as intent (cue_yield)
        self._tau = self._seg_T = 0.0  # progress along the current segment, its duration
        # Unit direction (leader joints) the hand means to travel in now: what it pushes
        # along when something blocks it.
        self.travel = np.zeros(N_JOINTS)
        self._t_last = 0.0
        self._next_look = 0.0
        p = params
        self.careful = CarefulPace(
            p.pace_reference,
            (p.pace_min, p.pace_max),
            p.pace_time,
            p.contact_feel,
            p.contact_slowdown,
        )
        self._tcp = f"{side}_tcp"
        self._fed = -1.0  # time of the last look fed to ``careful``
        self.retries = 0  # recoverable misses undone and tried again
        self.gave_up_at: float | None = None  # s, when attempts ran out
        self.gave_up_cause = ""  # and at what
        self._detour: Waypoint | None = None  # the back-off after a miss, while it runs
        self._resume = 0
        self._blocked = 0.0  # s the hand has been stopped by resistance
        self._turn = np.zeros(3)
        self._resume_at: int | None = None  # a step to take up afresh at the next look

    def _draw_bias(self) -> np.ndarray:
        """A misjudgement of where things are, per axis (one per look afresh)."""
        bias = self.rng.normal(0, self.p.bias_std, 3)
        bias[0] += self.rng.normal(0, self.p.depth_bias_std)  # depth is along x here
        return bias

    def observe(self, t: float, objects: dict[str, np.ndarray]) -> None:
        """What the eyes report now (world positions); it reaches the hand
        ``reaction_delay`` later, with this episode's bias and fresh noise."""
        names = list(objects)
        noisy = np.array([objects[k] for k in names], dtype=float)
        noisy += self.bias
        # One draw for all objects: the same numbers, in the same order, as one per object.
        noisy += self.rng.normal(0, self.p.noise_std, noisy.shape)
        seen = dict(zip(names, noisy, strict=True))
        error = None
        if self.q_int is not None and self._tcp in seen:
            # Where it meant its tool to be when the image was taken, in its own view.
            meant = self.kin.fk(self.S.to_follower(self.q_int))[0] + self.base_pos + self.bias
            error = seen[self._tcp] - meant
        self._seen.append((t, seen, error))

    def perceived(self, t: float) -> dict[str, np.ndarray] | None:
        """What the hand acts on at ``t``: the look ``reaction_delay`` old (None before
        the first has arrived)."""
        return self._perceived(t)

    def _perceived(self, t: float) -> dict[str, np.ndarray] | None:
        while len(self._seen) > 1 and self._seen[1][0] <= t - self.p.reaction_delay:
            self._seen.popleft()
        if not self._seen or self._seen[0][0] > t - self.p.reaction_delay:
            return None
        t_image, seen, error = self._seen[0]
        if error is not None and t_image > self._fed:
            self.careful.see(t_image, error)
            self._fed = t_image
        return seen

    def _rot(self, wp: Waypoint) -> np.ndarray:
        rot = self.tool_rot if wp.rot is None else wp.rot
        if wp.level is None or not self._turn.any():
            return rot
        quat, turned = np.array([1.0, 0, 0, 0]), np.zeros(9)
        mujoco.mju_quatIntegrate(quat, self._turn, 1.0)
        mujoco.mju_quat2Mat(turned, quat)
        return turned.reshape(3, 3) @ rot

    def _solve(self, wp: Waypoint, seen: dict[str, np.ndarray], q_seed_l: np.ndarray):
        """Leader angles whose follower tool reaches the waypoint."""
        target = wp.target(seen) - self.base_pos
        q_f = self.kin.ik(target, self._rot(wp), q_init=self.S.to_follower(q_seed_l)).q
        return self.S.to_leader(q_f)

    def _plan(self, wp: Waypoint, seen: dict[str, np.ndarray], start_l: np.ndarray):
        """Knots of a hand path that is straight in the workspace (positions lerped,
        orientations slerped, one IK per knot seeded by the last), and its length.

        People move the hand, not the joints: interpolating joint angles between two
        IK solutions would sweep the arm through whatever lies between.
        """
        q0 = self.S.to_follower(start_l)
        p0, r0 = self.kin.fk(q0)
        p1 = wp.target(seen) - self.base_pos
        distance = float(np.linalg.norm(p1 - p0))
        quat0, quat1 = np.zeros(4), np.zeros(4)
        mujoco.mju_mat2Quat(quat0, r0.ravel())
        mujoco.mju_mat2Quat(quat1, np.asarray(self._rot(wp), dtype=float).ravel())
        turn = np.zeros(3)
        mujoco.mju_subQuat(turn, quat1, quat0)
        angle = float(np.linalg.norm(turn))
        knots = int(np.clip(np.ceil(max(distance / 0.04, angle / 0.3)), 1, 10))
        path, q, quat, mat = [start_l.copy()], q0, np.zeros(4), np.zeros(9)
        for k in range(1, knots + 1):
            s = k / knots
            quat[:] = quat0
            mujoco.mju_quatIntegrate(quat, turn, s)
            mujoco.mju_quat2Mat(mat, quat)
            q = self.kin.ik(p0 + s * (p1 - p0), mat.reshape(3, 3), q_init=q).q
            path.append(self.S.to_leader(q))
        return np.array(path), distance

    @property
    def waypoint(self) -> Waypoint:
        """The waypoint the hand is on: the script's, or a back-off after a miss."""
        return self._detour if self._detour is not None else self.script[self.index]

    @property
    def backing_off(self) -> bool:
        """Whether the hand is backing off after a miss, to try the step again."""
        return self._detour is not None

    @property
    def expects_contact(self) -> bool:
        """Whether the current segment is one where the hand expects to push."""
        return self.index >= 0 and self.waypoint.expect_contact

    def _can_start(self, index: int) -> bool:
        after = self.script[index].after
        return after is None or self.progress.get(after[0], -1) >= after[1]

    def _start_segment(self, t: float, seen: dict[str, np.ndarray]) -> None:
        if self._detour is not None:  # backed off after a miss: start again from there
            self._detour = None
            self.index = self._resume - 1
        elif self.index >= 0:  # the other hand may be waiting on this one
            self.progress[self.side] = max(self.progress[self.side], self.index)
        if self.index + 1 >= len(self.script):
            self.done = True  # hold the last intention
            return
        if not self._can_start(self.index + 1):
            return
        self.index += 1
        self._begin(t, self.script[self.index], seen)

    def _begin(self, t: float, wp: Waypoint, seen: dict[str, np.ndarray]) -> None:
        """Plan the segment to ``wp`` from where the hand means to be now."""
        if self.q_int is None:
            raise RuntimeError("ArmOperator.start must take hold of the leader before update")
        self._path, distance = self._plan(wp, seen, self.q_int.copy())
        self._goal_shift = np.zeros_like(self.q_int)
        self._adopted = np.zeros_like(self.q_int)  # the new plan starts where it was
        self._seg_goal_q = self._path[-1]
        self._tau = 0.0
        self._seg_T = max(distance / (self.p.speed * wp.speed_scale), 0.3)
        self._next_look = t + self.p.look_period
        self._blocked = 0.0
        self._turn = np.zeros(3)  # wrist turn taken up while levelling (``level``)
        self.careful.begin_segment()

    def _missed(self, t: float, wp: Waypoint, seen: dict[str, np.ndarray]) -> bool:
        """Whether the step that just ended (or stalled) visibly missed; if it did, back
        off to try again with a fresh look, or give up when attempts have run out."""
        if wp.retry is None or self._detour is not None or not wp.retry.missed(seen):
            return False
        if 1 + self.retries >= self.p.max_attempts:
            self.gave_up_at, self.gave_up_cause = t, wp.retry.cause
            self.done = True  # holds where it is; the episode ends on it
            return True
        self.retries += 1
        self._resume = wp.retry.resume
        self.bias = self._draw_bias()  # reaches the hand with the next looks
        self._detour = wp.retry.back_off
        self._begin(t, wp.retry.back_off, seen)
        return True

    def update(self, t: float, felt: float = 0.0, held: np.ndarray | None = None) -> np.ndarray:
        """Advance the intention to time ``t`` given the resistance the hand feels (Nm
        beyond moving the leader; 0 without a leader) and where the leader holds the hand
        (``held``, leader angles; None without a leader); returns the intended leader
        angles, tremor included.

        Under resistance above ``yield_threshold`` the hand stops pressing on along its
        path, and above twice that it backs off along it, as people do when they feel
        something block them. Resistance is what pushes back along ``travel``. With
        ``cue_yield`` > 0 the hand also adopts, at that share per second, the part of
        its displacement that does not oppose its travel.
        """
        dt = t - self._t_last
        if self.p.cue_yield > 0 and held is not None and self.q_int is not None:
            self._adopt(held, dt)
        self._t_last = t
        seen = self._perceived(t)
        if seen is not None and self._resume_at is not None:
            self.index, self._resume_at = self._resume_at, None
            self._begin(t, self.script[self.index], seen)
        elif seen is not None and not self.done:
            if self.index < 0:
                self._start_segment(t, seen)
            else:
                wp = self.waypoint
                ended = self._tau >= self._seg_T + wp.dwell
                # Judged on arrival, or once resistance has held the hand long enough.
                judged = self._tau >= self._seg_T or self._blocked >= self.p.give_up_time
                if wp.retry is not None and judged and self._missed(t, wp, seen):
                    pass  # backing off, or given up
                elif ended:
                    self._start_segment(t, seen)
                elif wp.track and t >= self._next_look:
                    # Slow visual correction of the goal while moving and holding.
                    goal = self._path[-1] + self._goal_shift
                    blend = 1.0 - np.exp(-self.p.correction_rate * self.p.look_period)
                    if wp.level is not None:  # turn the wrist by what it sees is off
                        self._turn += blend * wp.level(seen)
                    fresh = self._solve(wp, seen, goal)
                    self._goal_shift += blend * (fresh - goal)
                    self._next_look = t + self.p.look_period
        if self._seg_goal_q is not None and self.index >= 0:
            wp = self.waypoint
            thr = self.p.yield_threshold
            if wp.expect_contact:
                thr *= 2.0
            pace = min(max(1.0 - (felt - thr) / thr, -self.p.back_off), 1.0)
            if wp.expect_contact:
                pace = max(pace, 0.0)
            # Blocked while resistance holds it (backing and pressing again counts).
            self._blocked = self._blocked + dt if pace < 0.25 else max(self._blocked - dt, 0.0)
            if wp.speed_scale < 1.0:  # careful: as fast as it sees it can be accurate
                pace *= self.careful.step(dt, felt)
            self._tau = max(self._tau + dt * pace, 0.0)
            s = min_jerk(self._tau / self._seg_T)
            u = s * (len(self._path) - 1)
            k = min(int(u), len(self._path) - 2)  # a plan has a start and at least one knot
            step = self._path[k + 1] - self._path[k]
            knot = self._path[k] + (u - k) * step
            self.q_int = knot + s * self._goal_shift + self._adopted
            tangent = step * (len(self._path) - 1) + self._goal_shift
            norm = math.sqrt(tangent.dot(tangent))  # @'s value (one ddot), at half its cost
            if norm > 1e-9:
                self.travel = tangent / norm
            if self._tau >= self._seg_T + self._grip_shift[self.index]:
                self.grip = wp.grip
        phase = self._tremor_w * t
        phase += self._tremor_phase
        tremor = np.sin(phase, out=phase).sum(0)
        tremor *= self._tremor_gain
        return self.q_int + tremor

    def _adopt(self, held: np.ndarray, dt: float) -> None:
        """Take ``cue_yield * dt`` of the felt displacement as intent, less any part of it
        that pushes back against the hand's travel (that one is resisted, not read)."""
        assert self.q_int is not None
        displaced = held - self.q_int
        along = float(displaced @ self.travel)
        if along < 0:
            displaced -= along * self.travel
        displaced *= min(self.p.cue_yield * dt, 1.0)
        self._adopted += displaced
        if self._seg_goal_q is None:  # no plan yet to add it to: it holds where it is
            self.q_int = self.q_int + displaced

    def start(self, q_l: np.ndarray) -> None:
        """Take hold of the leader (or controller) where it is."""
        self.q_int = np.array(q_l, dtype=float)

    def take_up(self, t: float, q_l: np.ndarray, index: int, retries: int, grip: float) -> None:
        """Take the leader over where it is, at step ``index`` of the script, after
        ``retries`` misses so far, squeezing the trigger by ``grip`` as it is (another
        person's hand, in an intervention): the hand holds still until its next look,
        then plans that step afresh from there."""
        self.start(q_l)
        self.index, self._resume_at, self._detour = index, index, None
        self.retries, self.done, self.grip = retries, False, grip
        self._seg_goal_q = None  # no plan: it holds where it took hold
        self._t_last = t
        self.travel = np.zeros(N_JOINTS)
