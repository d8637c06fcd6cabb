"""Episode monitor: success, generic failures (e-stop, object lost, time-out), the
task's own irreversible failures and an operator giving up, with the instant each first
happened.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from teleguide.arms import SIDES
from teleguide.sim.scene import SceneConfig
from teleguide.sim.tasks.base import Task

# The detail of an episode that failed because its operator gave up (:meth:`Monitor.give_up`).
GAVE_UP = "attempts exhausted"


@dataclass(frozen=True)
class SafetyLimits:
    """Collision detection of the followers, as a real arm's controller does it.

    A follower stops when the contact torque on any joint, or the net contact force on
    the arm, exceeds its limit. Grasp squeeze cancels in both (it is internal to the
    gripper), so holding an object never trips it; hitting something does.
    """

    joint_torque: tuple[float, ...] = (32.0, 32.0, 20.0, 20.0, 20.0, 13.0, 13.0)  # Nm
    contact_force: float = 90.0  # N, net on one arm
    # Time constant of the torque estimate the detector reads (a real arm's estimate
    # from motor currents is filtered over a few milliseconds).
    filter_s: float = 0.01


@dataclass
class Outcome:
    """How an episode ended."""

    success: bool
    cause: str  # "success" or the failure cause
    time: float  # s, when it ended
    event_time: float | None  # s, first irreversible event (failures), else None
    detail: str = ""  # what tripped it, for people reading the logs


class Monitor:
    """Watches one episode; :meth:`check` returns an outcome once the episode is over."""

    def __init__(
        self,
        task: Task,
        model: mujoco.MjModel,
        scene: SceneConfig,
        limits: SafetyLimits = SafetyLimits(),
        time_limit: float | None = None,
    ) -> None:
        self.task, self.model, self.scene, self.limits = task, model, scene, limits
        # s: the task's own (the paper's 30 s data episodes) unless the protocol sets one.
        self.time_limit = task.time_limit if time_limit is None else time_limit
        self._joint_limit = np.asarray(limits.joint_torque)
        self._filtered = np.zeros((len(SIDES), len(limits.joint_torque)))  # row per side
        self._ratio = np.zeros_like(self._filtered)
        self._alpha: float | None = None
        self._t_last = 0.0
        # Body -> side of the arm it belongs to, for net contact force per arm.
        self._body_side = np.full(model.nbody, -1)
        for i in range(model.nbody):
            name = model.body(i).name
            for k, side in enumerate(SIDES):
                if name.startswith(f"{side}_") and not name.endswith("mount"):
                    self._body_side[i] = k
        self._tracked = [model.body(b).id for b in task.tracked_bodies]
        self.outcome: Outcome | None = None
        self.peak_torque = 0.0
        self.peak_force = 0.0

    def net_contact_force(self, data: mujoco.MjData) -> np.ndarray:
        """Net contact force (world frame, N) on each arm, shape (2, 3)."""
        out = np.zeros((2, 3))
        ncon = data.ncon
        if ncon == 0:
            return out
        con = data.contact
        f6 = np.zeros(6)
        b1 = self._body_side[self.model.geom_bodyid[con.geom[:ncon, 0]]]
        b2 = self._body_side[self.model.geom_bodyid[con.geom[:ncon, 1]]]
        for i in np.flatnonzero((b1 >= 0) | (b2 >= 0)):
            if b1[i] == b2[i]:
                continue  # contact inside one arm: internal
            mujoco.mj_contactForce(self.model, data, int(i), f6)
            force = con.frame[i].reshape(3, 3).T @ f6[:3]  # on geom2
            if b2[i] >= 0:
                out[b2[i]] += force
            if b1[i] >= 0:
                out[b1[i]] -= force
        return out

    def check_safety(self, t: float, tau_ext: np.ndarray, data: mujoco.MjData):
        """Servo-rate collision detection from the followers' external joint torques
        (one row per side, in ``SIDES`` order); ends the episode on an e-stop."""
        if self.outcome is not None:
            return self.outcome
        if tau_ext.shape != self._filtered.shape:
            raise ValueError(f"tau_ext has shape {tau_ext.shape}, expected {self._filtered.shape}")
        alpha = self.filter_gain(t)
        filtered, ratio = self._filtered, self._ratio
        # filtered += alpha * (tau_ext - filtered), with ratio as the scratch row
        np.subtract(tau_ext, filtered, out=ratio)
        ratio *= alpha
        filtered += ratio
        np.abs(filtered, out=ratio)
        ratio /= self._joint_limit
        worst = ratio.item(ratio.argmax())  # the max (NaN too), at a quarter of max()'s cost
        return self.judge_safety(t, filtered, worst, data)

    @property
    def joint_limit(self) -> np.ndarray:
        """The joint torque limits (Nm), one per joint."""
        return self._joint_limit

    def filter_gain(self, t: float) -> float:
        """The gain of the torque estimate's low-pass at a tick at ``t`` (s): 1 at the
        first, then from the servo period the first two ticks show."""
        if self._alpha is None and t > self._t_last:
            self._alpha = 1.0 - np.exp(-(t - self._t_last) / max(self.limits.filter_s, 1e-9))
        self._t_last = t
        return self._alpha or 1.0

    def judge_safety(
        self, t: float, filtered: np.ndarray, worst: float, data: mujoco.MjData
    ) -> Outcome | None:
        """The e-stop decision at ``t``, given the filtered torque estimate (Nm, one row per
        side) and its largest share of a joint's limit, ``worst``."""
        self.peak_torque = max(self.peak_torque, worst)
        if worst > 1.0:
            ratio = np.abs(filtered) / self._joint_limit
            k, joint = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
            detail = f"{SIDES[k]} joint{joint + 1}: {filtered[k, joint]:.1f} Nm"
            return self._end(False, "estop_torque", t, t, detail + self._contacts(data))
        if worst > 0.2:  # only then is the net force worth computing
            force = float(np.linalg.norm(self.net_contact_force(data), axis=1).max())
            self.peak_force = max(self.peak_force, force)
            if force > self.limits.contact_force:
                detail = f"net contact force {force:.0f} N"
                return self._end(False, "estop_force", t, t, detail + self._contacts(data))
        return None

    def check(self, t: float, data: mujoco.MjData) -> Outcome | None:
        """Policy-rate check of success and every non-safety failure."""
        if self.outcome is not None:
            return self.outcome
        state = self.task.evaluate(self.model, data)
        if state.failure is not None:
            return self._end(False, state.failure, t, t)
        table_z = self.scene.table_height
        hx, hy = self.scene.table_size
        for body in self._tracked:
            x, y, z = data.xpos[body]
            off = abs(x - self.scene.table_center_x) > hx or abs(y) > hy
            if z < table_z - 0.05 or (off and z < table_z + 0.02):
                return self._end(False, "object_off_table", t, t)
        if state.success:
            return self._end(True, "success", t, None)
        if t >= self.time_limit:
            return self._end(False, "timeout", t, t)
        return None

    def give_up(self, t: float, cause: str) -> Outcome:
        """The operator ran out of attempts at a recoverable step: the episode fails now,
        with the step's cause, and this instant is its failure frame."""
        if self.outcome is not None:
            return self.outcome
        return self._end(False, cause, t, t, GAVE_UP)

    def _contacts(self, data: mujoco.MjData) -> str:
        pairs = set()
        for i in range(data.ncon):
            g1, g2 = data.contact.geom[i]
            b1, b2 = self.model.geom_bodyid[g1], self.model.geom_bodyid[g2]
            if self._body_side[b1] >= 0 or self._body_side[b2] >= 0:
                pairs.add(f"{self.model.body(b1).name}/{self.model.body(b2).name}")
        return f" (contacts: {', '.join(sorted(pairs))})" if pairs else ""

    def _end(
        self, success: bool, cause: str, t: float, event: float | None, detail: str = ""
    ) -> Outcome:
        self.outcome = Outcome(
            success=success, cause=cause, time=t, event_time=event, detail=detail
        )
        return self.outcome
