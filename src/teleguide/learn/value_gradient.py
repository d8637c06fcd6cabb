"""A corrective direction from the learned state value and the arms' kinematics.

No critic trained on teleoperation episodes ranks one command against another (the
operators' commands are nearly a function of the state), but the value ranks *states* well
and the kinematics are known. So the direction is the value's gradient along a consistent
small displacement of each tool: a Cartesian step ``dx`` of one follower's tool moves its
joints by ``J^+ [dx; 0]`` (the orientation kept), its leader's by ``S^-1`` of that, and every
part that hand holds by ``dx``, and the goal-frame features of those parts with them
(:mod:`teleguide.data.goal_frames`). The value is the critic's ``Q~`` at the operator's
own command, the failure head's ``1 - p^(H)``, or the goal value
(:mod:`teleguide.learn.goal_value`), a function of the goal-frame positions alone
(``GuidanceConfig.gradient_value``), which asks for nothing where no part is within the
radius it was fitted on. The gradient is central differences over ``+-dx`` along x and y
(and z where the correction keeps a vertical part): one batched pass of the displaced
states (the goal value's are its inputs alone, the parts' goal-frame positions). The
correction is ``a_assist = a_tele + J_p^+ v``, the least joint motion that moves the tool
at ``v``, a capped step along the gradient.

This is predict-then-assist in the manner of shared autonomy's hindsight optimisation
(Javdani et al., 2015), with the learned value in place of a known set of goals. What a
hand holds is read from the state: a body counts as held by the nearest tool whose gripper
is closed, within :data:`GRASP_RADIUS` of it.

NumPy and MuJoCo (the Jacobians) only.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from teleguide import _fast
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
# Eight unit moves across a goal's axis, where holding back looks for a safer place.
RING = np.stack([np.cos(np.arange(8) * np.pi / 4), np.sin(np.arange(8) * np.pi / 4)], axis=1)
# Added to J J^T before it is inverted: 1e-6 (m or rad)^2 keeps J^+ within a part in 10^4 of
# the exact pseudo-inverse away from singularities, and bounded at them.
PSEUDOINVERSE_DAMPING = 1e-6


Pose = tuple[np.ndarray, np.ndarray]  # a tool's world position (3,) and its Jacobian (6, 7)

GRASP_RADIUS = 0.15  # m from a tool within which a part counts as held by it
# Gripper closure (0 open, 1 shut) above which a hand holds what is near it: the cup held
# across its 6.4 cm leaves its hand about 0.4 closed (a test measures it); an open hand
# reads 0.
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
        near_value: GoalValue | None = None,
    ) -> None:
        self.model, self.config, self.goal_value = model, config, goal_value
        # The near-term value holds back where the guidance asks it to, and only then.
        self._near = config.gradient_hold_back and config.hold_back_value == "near"
        if self._near and (goal_value is None or near_value is None):
            raise ConfigError(
                "hold-back value 'near' needs the model's goal value and its near-term value "
                "(goal_value.safetensors and near_value.safetensors, written by teleguide "
                "train with --goal-value-steps > 0 and --near-value-steps > 0); this model "
                f"has {'no goal value' if goal_value is None else 'no near-term value'}"
            )
        if self._near and list(near_value.inputs) != list(goal_value.inputs):  # type: ignore[union-attr]
            raise ConfigError("the near-term value and the goal value read different inputs")
        self.near_value = near_value if self._near else None
        # The hold-back's remembered speed per side, and its decay per call (a policy tick).
        self._hold = np.zeros(len(SIDES))
        memory = config.hold_back_memory_s
        self._hold_decay = math.exp(-config.dt_pi / memory) if memory > 0 else 0.0
        keys = model.observation_keys
        if STATE not in keys or ENVIRONMENT not in keys:
            raise ConfigError(
                f"the {DIRECTION} direction moves the tools and the parts they hold: the model "
                f"must read {STATE} and {ENVIRONMENT}; it reads {list(keys)}"
            )
        if config.gradient_value == "goal" and goal_value is None:
            raise ConfigError(
                "gradient value 'goal' needs the model's goal value (goal_value.safetensors, "
                "written by teleguide train with --goal-value-steps > 0 on a dataset whose "
                "object features have goal frames); this model has none"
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
        self._body_positions = np.array([self._bodies[b] for b in bodies], dtype=np.intp)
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
        # The goal value reads the relations' positions alone: each relation's columns among
        # its inputs, so that its displaced inputs are built without whole observations.
        self._goal_relations = []
        if goal_value is not None:
            column = {int(i): k for k, i in enumerate(goal_value.inputs)}
            for positions, part, goal, quat in self._relations:
                if all(int(i) in column for i in positions):
                    columns = _ids(column[int(i)] for i in positions)
                    self._goal_relations.append((columns, part, goal, quat))
        # The axes along which each tool is displaced: across only (x, y) unless the
        # correction keeps the gradient's vertical part, or its upward part.
        holds_back_by_slope = config.gradient_hold_back and config.hold_back_value == "goal"
        self._axes = 3 if config.gradient_vertical or holds_back_by_slope else 2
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
        if not closed:
            return {}
        offsets = s[self._body_positions][:, None, :] - np.stack([tools[c] for c in closed])
        distances = np.sqrt(_fast.einsum("bsk,bsk->bs", offsets, offsets))  # (bodies, closed)
        nearest = distances.argmin(axis=1)
        return {
            body: closed[k]
            for body, k, d in zip(self._bodies, nearest, distances.min(axis=1), strict=True)
            if d < GRASP_RADIUS
        }

    def _tool(self, q: np.ndarray, side: str) -> Pose:
        """One arm's tool position (world) and its geometric Jacobian (6, 7)."""
        position, jacobian = self.kin.fk_jacobian(q)
        return position + self._bases[side], jacobian

    def _tools(self, s: np.ndarray) -> dict[str, Pose]:
        """Each side's tool position and Jacobian at one raw observation ``s``."""
        return {side: self._tool(s[self._follower[side]], side) for side in SIDES}

    def _tool_velocity(self, jacobians: Mapping[str, Pose], a: np.ndarray) -> np.ndarray:
        """Each tool's velocity (m/s, world; ``3 * len(SIDES)``) at the joint-velocity
        command ``a`` (action units)."""
        return np.concatenate([jacobians[side][1][:3] @ a[self._slices[side]] for side in SIDES])

    def _score(self, s: np.ndarray, a: np.ndarray) -> tuple[float, float | None]:
        """The critic's raw score and the failure probability of one ``(s, a)``."""
        q, p, _ = self.model.evaluate(s[None], a[None], True, self.model.directions[0])
        return float(q[0]), None if p is None else float(p[0])

    @staticmethod
    def _keeping(jacobian: np.ndarray) -> np.ndarray:
        """The joint motion per unit Cartesian step of the tool with its orientation kept:
        ``J^+`` of the 6-D Jacobian, its first three columns (7, 3), so that a displaced
        state is a consistent one. A damped solve: a few microseconds, an SVD tens."""
        gram = jacobian @ jacobian.T
        gram[np.diag_indices(6)] += PSEUDOINVERSE_DAMPING
        return jacobian.T @ np.linalg.solve(gram, IDENTITY6[:, :3])

    @staticmethod
    def _least(jacobian: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """The least joint motion that moves the tool at ``velocity``: ``J_p^+ v`` of the
        position rows alone (holding the orientation too asks for large joint motions,
        which the anisotropic law then resists)."""
        rows = jacobian[:3]
        gram = rows @ rows.T
        gram[np.diag_indices(3)] += PSEUDOINVERSE_DAMPING
        return rows.T @ _fast.solve_vector(gram, velocity)

    def _steps(self, s: np.ndarray, jacobians: Mapping[str, Pose], joints: bool) -> np.ndarray:
        """What a unit step of each tool changes in ``s``: ``(3 * len(SIDES), obs_dim)``,
        row ``3 i + k`` for side ``i``'s tool along world axis ``k``: its held parts and
        their goal-frame features, and its joints where ``joints`` (the goal value reads
        none). ``jacobians`` are each side's tool position and Jacobian."""
        tools = {side: position for side, (position, _) in jacobians.items()}
        held = self._held(s, tools)
        blocks = []
        for side in SIDES:
            block = np.zeros((3, len(s)))
            if joints:
                keep = self._keeping(jacobians[side][1])
                block[:, self._follower[side]] = keep.T
                block[:, self._leader[side]] = keep.T / self._leader_gain[side]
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
        return np.concatenate(blocks)

    def _goal_steps(
        self, s: np.ndarray, tools: Mapping[str, np.ndarray], axes: int | None = None
    ) -> np.ndarray:
        """What a unit step of each tool changes in the goal value's inputs: ``(axes *
        len(SIDES), inputs)``, row ``axes * i + k`` for side ``i``'s tool along world axis
        ``k`` (the rows of :meth:`_steps` on the goal value's inputs alone, for the first
        ``axes`` axes, by default the ``self._axes`` it is displaced along). ``tools`` are
        each side's position."""
        held = self._held(s, tools)
        axes = self._axes if axes is None else axes
        steps = np.zeros((axes * len(SIDES), len(self.goal_value.inputs)))  # type: ignore[union-attr]
        for i, side in enumerate(SIDES):
            moved = {b for b, h in held.items() if h == side}
            if not moved:
                continue
            block = steps[axes * i : axes * i + axes]
            for columns, part, goal, quat in self._goal_relations:
                sign = (part in moved) - (goal in moved)
                if sign:  # (R^T e_k) is row k of R
                    rows = IDENTITY3 if quat is None else quat_matrix(s[quat])
                    block[:, columns] += sign * rows[:axes]
        return steps

    def _gradients(
        self, s: np.ndarray, a: np.ndarray, jacobians: Mapping[str, Pose]
    ) -> tuple[np.ndarray, np.ndarray]:
        """Each tool's value gradient (value per metre, world frame; ``3 * len(SIDES)``) at
        one observation ``s``: central differences over ``+-gradient_step`` along the
        consistent steps of each tool, in one batched pass; and how far a unit upward step
        of each tool raises the parts it holds over their goals (``len(SIDES)``; negative
        for a hand that holds the goal, 0 where the vertical is neither displaced nor held
        back by the near-term value). The goal
        value reads the displaced parts alone (its exact slope, tried at ``a1956aa``,
        agreed less with the oracle and completed fewer validation trials than these 5 mm
        differences, which smooth the fitted value's small wiggles), along x and y only
        where the correction goes across (its vertical entries are then 0, not measured);
        the critic and the failure head score the displaced states, joints and all, at
        the operator's command ``a``, along all three axes."""
        step = self.config.gradient_step
        goal = self.goal_value if self.config.gradient_value == "goal" else None
        lift = np.zeros(len(SIDES))
        if goal is not None:
            tools = {side: position for side, (position, _) in jacobians.items()}
            if self._near and self._axes == 2:  # the rise too, for the hold-back's lift
                rises = self._goal_steps(s, tools, axes=3)
                for columns, *_ in self._goal_relations:
                    lift += rises[2::3, columns[2]]
                steps = np.delete(rises, np.s_[2::3], axis=0)  # the same rows as axes=2's
            else:
                steps = self._goal_steps(s, tools)
            h = step * steps
            x = s[goal.inputs]
            values = goal.success_of_inputs(np.concatenate([x + h, x - h]))
            n, axes = len(h), self._axes
            diff = (values[:n] - values[n:]) / (2 * step)
            if axes == 3:
                for columns, *_ in self._goal_relations:
                    lift += steps[2::3, columns[2]]
                return diff, lift
            out = np.zeros(3 * len(SIDES))
            for i in range(len(SIDES)):
                out[3 * i : 3 * i + axes] = diff[axes * i : axes * i + axes]
            return out, lift
        steps = self._steps(s, jacobians, joints=True)
        for positions, *_ in self._relations:
            lift += steps[2::3, positions[2]]
        h = step * steps
        displaced = np.concatenate([s + h, s - h])
        commands = np.repeat(a[None], len(displaced), axis=0)
        q_d, p_d, _ = self.model.evaluate(displaced, commands, True, self.model.directions[0])
        values = self._values(q_d, p_d)
        n = len(steps)
        return (values[:n] - values[n:]) / (2 * step), lift

    def _held_back(self, s: np.ndarray, lift: np.ndarray) -> np.ndarray:
        """Each tool's vertical speed (m/s, world; ``len(SIDES)``, signed) that holds the
        part it holds back over its goal: where a move across of ``hold_back_radius``
        would make a failure in the next seconds less likely (the near-term value higher)
        by more than the threshold, the part is misaligned where it matters, and going on
        down is what to resist. ``lift`` is how far each tool's unit rise raises its held
        parts over their goals (:meth:`_gradients`): a hand that holds the part rises, one
        that holds its goal sinks, sharing the speed; never a push in."""
        c, near = self.config, self.near_value
        x = s[near.inputs]  # type: ignore[union-attr]
        rows = [x[None]]
        for columns, *_ in self._goal_relations:
            across = np.repeat(x[None], len(RING), axis=0)
            across[:, columns[:2]] += c.hold_back_radius * RING
            rows.append(across)
        values = near.success_of_inputs(np.concatenate(rows))  # type: ignore[union-attr]
        excess = float(values[1:].max() - values[0]) - c.hold_back_threshold
        holding = np.abs(lift) > 0.5  # a hand that holds the part or its goal upright
        if excess <= 0.0 or not holding.any():
            return np.zeros(len(SIDES))
        speed = c.gradient_cap * min(1.0, excess / c.hold_back_saturation)
        return np.where(holding, np.sign(lift) * speed, 0.0) / int(holding.sum())

    def free_motion(self, s: np.ndarray, a: np.ndarray, seconds: float) -> np.ndarray:
        """How far the goal value's inputs would move in ``seconds`` if the parts each hand
        holds moved rigidly with its tool at the joint-velocity command ``a`` (action
        units) from the raw observation ``s``: the arms' kinematics and the grasp alone,
        no contact (what :mod:`teleguide.learn.dynamics` corrects)."""
        s64, a64 = np.asarray(s, dtype=np.float64), np.asarray(a, dtype=np.float64)
        jacobians = self._tools(s64)
        tools = {side: position for side, (position, _) in jacobians.items()}
        steps = self._goal_steps(s64, tools, axes=3)
        return seconds * (self._tool_velocity(jacobians, a64) @ steps)

    def _values(self, q: np.ndarray, p: np.ndarray | None) -> np.ndarray:
        """The configured critic value (``q`` or ``aux``) from the critic's raw scores
        ``q`` and the failure head's ``p``."""
        if self.config.gradient_value == "aux":
            if p is None:
                raise ConfigError("the model gave no failure probability")
            return 1.0 - np.asarray(p, dtype=float)
        cal = self.model.calibration
        return np.asarray(q if cal is None else cal.normalise(q), dtype=float)

    def step(
        self, s: np.ndarray, a: np.ndarray
    ) -> tuple[float, float | None, dict[str, np.ndarray], np.ndarray]:
        """At one raw observation ``s`` and command ``a``: the critic's score and the
        failure probability of ``(s, a)``, each tool's value gradient (value per metre,
        world frame; empty where the goal value does not cover ``s``), and the
        joint-velocity correction. With ``hold_back_memory_s`` > 0 a hold-back outlasts the
        call that asked for it: calls are taken as consecutive policy ticks."""
        c = self.config
        s64, a64 = np.asarray(s, dtype=np.float64), np.asarray(a, dtype=np.float64)
        score, failure = self._score(s64, a64)
        correction = np.zeros(self.act_dim)
        goal = self.goal_value if c.gradient_value == "goal" else None
        if goal is not None and not goal.covers(s64[None])[0]:  # outside where it was fitted
            self._hold[:] = 0.0
            return score, failure, {}, correction
        jacobians = self._tools(s64)
        diff, lift = self._gradients(s64, a64, jacobians)
        gradients = {side: diff[3 * i : 3 * i + 3] for i, side in enumerate(SIDES)}
        if self._near:
            asked = self._held_back(s64, lift)
            # A peak that decays: the larger of what is asked now and what was held.
            kept = self._hold * self._hold_decay
            self._hold = np.where(np.abs(asked) >= np.abs(kept), asked, kept)
            for i, rise in enumerate(self._hold):
                if rise != 0.0:
                    up = np.array([0.0, 0.0, rise])
                    correction[self._slices[SIDES[i]]] += self._least(jacobians[SIDES[i]][1], up)
        for i, (side, grad) in enumerate(gradients.items()):
            # Holding back: the vertical part is kept where it raises the held part over
            # its goal (a hand holding the goal lowers it), never where it pushes in.
            holds_back = c.gradient_hold_back and grad[2] * lift[i] > 0.0
            if not c.gradient_vertical and not holds_back:
                grad = grad * ACROSS
            elif holds_back and c.gradient_hold_back_gain != 1.0:
                grad = grad * np.array([1.0, 1.0, c.gradient_hold_back_gain])
            norm = math.sqrt(float(grad @ grad))
            if not math.isfinite(norm) or norm == 0.0:
                continue  # a flat or broken value asks for nothing
            speed = c.gradient_cap * min(1.0, norm / c.gradient_saturation)
            velocity = (speed / norm) * grad
            correction[self._slices[side]] += self._least(jacobians[side][1], velocity)
        return score, failure, gradients, correction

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
