"""A corrective direction from the learned state value and the arms' kinematics.

No critic trained on teleoperation episodes ranks one command against another (the
operators' commands are nearly a function of the state), but the value ranks *states* well
and the kinematics are known. So the direction is the value's gradient along a consistent
small displacement of each tool: a Cartesian step ``dx`` of one follower's tool moves its
joints by ``J^+ [dx; 0]`` (the orientation kept), its leader's by ``S^-1`` of that, and every
part that hand holds by ``dx``, and the goal-frame features of those parts with them
(:mod:`teleguide.data.goal_frames`). The value of each displaced state is scored at the
operator's own command; central differences over ``+-dx`` along x, y and z give each tool's
gradient, and ``a_assist = a_tele + J_p^+ v`` (the least joint motion that moves the tool at
``v``) with ``v`` a capped step along it. The
value is the critic's ``Q~`` at the operator's command, the failure head's ``1 - p^(H)``,
or the goal value (:mod:`teleguide.learn.goal_value`), a function of the goal-frame
positions alone (``GuidanceConfig.gradient_value``), which asks for nothing where no part
is within the radius it was fitted on.

This is predict-then-assist in the manner of shared autonomy's hindsight optimisation
(Javdani et al., 2015), with the learned value in place of a known set of goals. What a
hand holds is read from the state: a body counts as held by the nearest tool whose gripper
is closed, within :data:`GRASP_RADIUS` of it.

NumPy and MuJoCo (the Jacobians) only; one batched pass of the networks per policy tick.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from teleguide.arms import N_JOINTS, SIDES
from teleguide.assist.guidance import GuidanceConfig
from teleguide.assist.model import AssistModel
from teleguide.data.goal_frames import quat_matrix
from teleguide.data.schema import ENVIRONMENT, STATE, action_slices, observation_size, state_names
from teleguide.errors import ConfigError
from teleguide.learn.export import GoalValue
from teleguide.robot.kinematics import ArmKinematics

DIRECTION = "value_gradient"
IDENTITY3, IDENTITY6 = np.eye(3), np.eye(6)
ACROSS = np.array([1.0, 1.0, 0.0])  # keeps a world vector's horizontal part
# Added to J J^T before it is inverted: 1e-6 (m or rad)^2 keeps J^+ within a part in 10^4 of
# the exact pseudo-inverse away from singularities, and bounded at them.
PSEUDOINVERSE_DAMPING = 1e-6


GRASP_RADIUS = 0.15  # m from a tool within which a part counts as held by it
# Gripper closure (0 open, 1 shut) above which a hand holds what is near it: the cup held
# across its 6.4 cm reads 0.38, a peg or a handle more; an open hand reads 0.
GRIPPER_CLOSED = 0.2


def _ids(entries) -> np.ndarray:
    """Indices as an array: NumPy indexes by one faster than by a list."""
    return np.fromiter(entries, dtype=np.intp)


class ValueGradient:
    """An :class:`AssistModel` with the ``value_gradient`` direction added to ``model``'s.

    ``environment_names`` name the model's object features; ``bases`` is each follower's
    base position in the world (m) and ``leader_gains`` each coupling's ``S`` diagonal;
    ``config``'s ``gradient_*`` fields set the differences and the correction's size.
    """

    def __init__(
        self,
        model: AssistModel,
        environment_names: Sequence[str],
        bases: Mapping[str, np.ndarray],
        leader_gains: Mapping[str, np.ndarray],
        config: GuidanceConfig = GuidanceConfig(),
        kinematics: ArmKinematics | None = None,
        goal_value: GoalValue | None = None,
    ) -> None:
        self.model, self.config, self.goal_value = model, config, goal_value
        if config.gradient_value == "goal" and goal_value is None:
            raise ConfigError(
                "gradient value 'goal' needs the model's goal value (goal_value.safetensors, "
                "written by teleguide train with --goal-value-steps > 0 on a dataset whose "
                "object features have goal frames); this model has none"
            )
        keys = model.observation_keys
        if STATE not in keys or ENVIRONMENT not in keys:
            raise ConfigError(
                f"the {DIRECTION} direction moves the tools and the parts they hold: the model "
                f"must read {STATE} and {ENVIRONMENT}; it reads {list(keys)}"
            )
        names = list(environment_names)
        start = {k: observation_size(keys[:i], len(names)) for i, k in enumerate(keys)}
        state, env = start[STATE], start[ENVIRONMENT]
        at = {n: state + i for i, n in enumerate(state_names())}
        joints = range(1, N_JOINTS + 1)
        self._follower = {s: _ids(at[f"{s}_joint{j}.pos"] for j in joints) for s in SIDES}
        self._leader = {s: _ids(at[f"{s}_leader_joint{j}.pos"] for j in joints) for s in SIDES}
        self._gripper = {s: at[f"{s}_gripper.pos"] for s in SIDES}
        index = {n: env + i for i, n in enumerate(names)}
        bodies = [n[:-3] for n in names if n.endswith(".qw") and "@" not in n]
        self._bodies = {b: _ids(index[f"{b}.{a}"] for a in "xyz") for b in bodies}
        # Each goal-frame relation: its position entries, its part, its goal, and the goal's
        # quaternion entries (None for a site goal, whose frame is the world's).
        self._relations = []
        for n in names:
            if "@" in n and n.endswith(".x"):
                part, goal = n[:-2].split("@")
                quat = (
                    _ids(index[f"{goal}.q{a}"] for a in "wxyz") if f"{goal}.qw" in index else None
                )
                positions = _ids(index[f"{n[:-2]}.{a}"] for a in "xyz")
                self._relations.append((positions, part, goal, quat))
        self._bases = {s: np.asarray(bases[s], dtype=float) for s in SIDES}
        self._leader_gain = {s: np.asarray(leader_gains[s], dtype=float) for s in SIDES}
        self._slices = action_slices()
        self.kin = kinematics or ArmKinematics()
        self.calibration, self.warning = model.calibration, model.warning
        self.obs_dim, self.act_dim = model.obs_dim, model.act_dim
        self.observation_keys = model.observation_keys
        self.directions = (*model.directions, DIRECTION)

    def _held(self, s: np.ndarray, tools: Mapping[str, np.ndarray]) -> dict[str, str]:
        """Body -> the side holding it, for one observation."""
        closed = [side for side in SIDES if s[self._gripper[side]] > GRIPPER_CLOSED]
        held: dict[str, str] = {}
        if not closed:
            return held
        for body, entries in self._bodies.items():
            distance = {side: float(np.linalg.norm(s[entries] - tools[side])) for side in closed}
            side = min(distance, key=distance.__getitem__)
            if distance[side] < GRASP_RADIUS:
                held[body] = side
        return held

    def _tool(self, q: np.ndarray, side: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One arm's tool position (world); the joint motion per unit Cartesian step of its
        tool with the orientation kept, ``J^+`` of the 6-D Jacobian, its first three columns
        (7, 3: a displaced state is a consistent one); and the least joint motion per unit
        tool velocity, ``J_p^+`` of the position rows alone (7, 3: what the correction asks
        of the operator; holding the orientation too asks for large joint motions that the
        anisotropic law then resists). Damped solves: a few microseconds, an SVD tens."""
        position, jacobian = self.kin.fk_jacobian(q)
        gram = jacobian @ jacobian.T
        gram[np.diag_indices(6)] += PSEUDOINVERSE_DAMPING
        keep = jacobian.T @ np.linalg.solve(gram, IDENTITY6[:, :3])
        rows = jacobian[:3]
        gram3 = rows @ rows.T
        gram3[np.diag_indices(3)] += PSEUDOINVERSE_DAMPING
        return position + self._bases[side], keep, rows.T @ np.linalg.solve(gram3, IDENTITY3)

    def _displaced(self, s: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """``(1 + 2 * 3 * len(SIDES), obs_dim)`` observations: ``s`` itself, then each tool
        moved by ``+step`` along x, y, z, then by ``-step`` (side by side); and each side's
        ``J_p^+`` (7, 3), for the correction."""
        step = self.config.gradient_step
        tools, pinv, least = {}, {}, {}
        for side in SIDES:
            tools[side], pinv[side], least[side] = self._tool(s[self._follower[side]], side)
        held = self._held(s, tools)
        # Row k of a side's block is what a unit step of its tool along axis k changes.
        blocks = []
        for side in SIDES:
            block = np.zeros((3, len(s)))
            block[:, self._follower[side]] = pinv[side].T
            block[:, self._leader[side]] = pinv[side].T / self._leader_gain[side]
            moved = {b for b, h in held.items() if h == side}
            for body in moved:
                block[:, self._bodies[body]] += IDENTITY3
            for positions, part, goal, quat in self._relations:
                sign = (part in moved) - (goal in moved)
                if sign:  # (R^T e_k) is row k of R
                    block[:, positions] += sign * (
                        IDENTITY3 if quat is None else quat_matrix(s[quat])
                    )
            blocks.append(block)
        change = step * np.concatenate(blocks)
        return np.concatenate([s[None], s + change, s - change]), least

    def _values(self, s: np.ndarray, q: np.ndarray, p: np.ndarray | None) -> np.ndarray:
        """The configured value of observations ``s``, from the critic's raw scores ``q``
        and the failure head's ``p`` there."""
        if self.goal_value is not None and self.config.gradient_value == "goal":
            return self.goal_value.success(s)
        if self.config.gradient_value == "aux":
            if p is None:
                raise ConfigError("the model gave no failure probability")
            return 1.0 - np.asarray(p, dtype=float)
        cal = self.model.calibration
        return np.asarray(q if cal is None else cal.normalise(q), dtype=float)

    def step(
        self, s: np.ndarray, a: np.ndarray
    ) -> tuple[float, float | None, dict[str, np.ndarray], np.ndarray]:
        """At one raw observation ``s`` and command ``a``, from one pass of the networks:
        the critic's score and the failure probability of ``(s, a)``, each tool's value
        gradient (value per metre, world frame), and the joint-velocity correction."""
        c = self.config
        displaced, pinv = self._displaced(np.asarray(s, dtype=np.float64))
        # The goal value alone reads the displaced states: the critic scores the frame.
        goal = self.goal_value if c.gradient_value == "goal" else None
        rows = 1 if goal is not None else len(displaced)
        commands = np.repeat(np.asarray(a, dtype=np.float64)[None], rows, axis=0)
        q, p, _ = self.model.evaluate(displaced[:rows], commands, True, self.model.directions[0])
        values = self._values(displaced, q, p)
        n = 3 * len(SIDES)
        diff = (values[1 : 1 + n] - values[1 + n :]) / (2 * c.gradient_step)
        gradients = {side: diff[3 * i : 3 * i + 3] for i, side in enumerate(SIDES)}
        correction = np.zeros(self.act_dim)
        if goal is not None and not goal.covers(displaced[:1])[0]:  # outside where it was fitted
            return float(q[0]), None if p is None else float(p[0]), gradients, correction
        for side, grad in gradients.items():
            if not c.gradient_vertical:
                grad = grad * ACROSS
            norm = float(np.linalg.norm(grad))
            if not np.isfinite(norm) or norm == 0.0:
                continue  # a flat or broken value asks for nothing
            speed = c.gradient_cap * min(1.0, norm / c.gradient_saturation)
            correction[self._slices[side]] += pinv[side] @ (speed * grad / norm)
        return float(q[0]), None if p is None else float(p[0]), gradients, correction

    def correction(self, s: np.ndarray, a: np.ndarray) -> np.ndarray:
        """The joint-velocity correction (action units) of one observation."""
        return self.step(s, a)[3]

    def evaluate(
        self, s: np.ndarray, a: np.ndarray, failure: bool = True, direction: str = "actor"
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
        """The model's score of ``a``; with ``value_gradient``, ``a`` plus the correction."""
        if direction != DIRECTION:
            return self.model.evaluate(s, a, failure, direction)
        s64, a64 = np.asarray(s, dtype=np.float64), np.asarray(a, dtype=np.float64)
        steps = [self.step(x, u) for x, u in zip(s64, a64, strict=True)]
        q = np.array([r[0] for r in steps])
        p = np.array([r[1] for r in steps], dtype=float) if failure else None
        return q, p, a64 + np.stack([r[3] for r in steps])
