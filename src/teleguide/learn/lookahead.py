"""A corrective direction that looks ahead: candidate commands scored by the goal value
at the state the look-ahead model says they lead to.

The value gradient (:mod:`teleguide.learn.value_gradient`) asks which way the goal value
rises from where the parts are *now*. This direction asks where they will be a chunk of
frames on (:mod:`teleguide.learn.dynamics`, 0.12 s by default) if the operator's command
``a_tele`` goes on, and if it goes on with each tool moved a little along each world axis,
and scores each by the goal value there, less the look-ahead members' disagreement
(pessimism, as MOPO and MOReL charge for a model's doubt)::

    candidates  v_c = 0, and +-gradient_step / T along x, y and z for each tool
                (each a step of gradient_step beyond the operator's over the chunk T)
    x^_c        = x + delta(a_tele + J_p^+ v_c) + mean_k f_k(...)            (dynamics)
    score_c     = V(x^_c) - lookahead_pessimism * spread_c
    v           = sum_c w_c v_c,  w = softmax(score / lookahead_temperature)   (MPPI)

and ``a_assist = a_tele + J_p^+ v`` per tool, the least joint motion, as the value
gradient maps its step. Where every candidate scores alike (a flat value, or the tool
holds nothing), the opposite candidates cancel and nothing is asked. NumPy only.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace

import numpy as np

from teleguide.arms import SIDES
from teleguide.assist.guidance import GuidanceConfig
from teleguide.assist.model import AssistModel
from teleguide.errors import ConfigError
from teleguide.learn.export import GoalDynamics, GoalValue
from teleguide.learn.value_gradient import ValueGradient
from teleguide.robot.kinematics import ArmKinematics

DIRECTION = "model"


def _candidates() -> np.ndarray:
    """Unit tool velocities ``(C, len(SIDES) * 3)``: none, then each side's tool along
    each world axis, both ways."""
    rows = [np.zeros(3 * len(SIDES))]
    for i in range(3 * len(SIDES)):
        for sign in (1.0, -1.0):
            row = np.zeros(3 * len(SIDES))
            row[i] = sign
            rows.append(row)
    return np.array(rows)


class Lookahead(ValueGradient):
    """An :class:`AssistModel` with the ``model`` direction added to ``model``'s (the
    arguments are :class:`ValueGradient`'s, and the look-ahead model ``dynamics``)."""

    def __init__(
        self,
        model: AssistModel,
        environment_names: Sequence[str],
        bases: Mapping[str, np.ndarray],
        leader_gains: Mapping[str, np.ndarray],
        config: GuidanceConfig,
        kinematics: ArmKinematics | None,
        goal_value: GoalValue | None,
        dynamics: GoalDynamics | None,
    ) -> None:
        if goal_value is None or dynamics is None:
            raise ConfigError(
                "guidance direction 'model' needs the model's goal value and look-ahead model "
                "(goal_value.safetensors and dynamics.safetensors, written by teleguide train "
                "with --goal-value-steps > 0 and --dynamics-steps > 0); this model has "
                f"{'no goal value' if goal_value is None else 'no look-ahead model'}"
            )
        if list(dynamics.inputs) != list(goal_value.inputs):
            raise ConfigError("the look-ahead model and the goal value read different inputs")
        super().__init__(
            model,
            environment_names,
            bases,
            leader_gains,
            replace(config, gradient_value="goal"),
            kinematics,
            goal_value,
        )
        self.dynamics = dynamics
        self._candidates = _candidates()
        self.directions = (*model.directions, DIRECTION)

    def step(
        self, s: np.ndarray, a: np.ndarray
    ) -> tuple[float, float | None, dict[str, np.ndarray], np.ndarray]:
        """At one raw observation ``s`` and command ``a``: the critic's score and the
        failure probability of ``(s, a)``, each tool's chosen velocity offset (m/s, world;
        empty where the goal value does not cover ``s``), and the joint-velocity
        correction."""
        c, goal, dynamics = self.config, self.goal_value, self.dynamics
        assert goal is not None  # checked at construction
        s64, a64 = np.asarray(s, dtype=np.float64), np.asarray(a, dtype=np.float64)
        score, failure = self._score(s64, a64)
        correction = np.zeros(self.act_dim)
        if not goal.covers(s64[None])[0]:
            return score, failure, {}, correction
        jacobians = self._tools(s64)
        tools = {side: position for side, (position, _) in jacobians.items()}
        steps = self._goal_steps(s64, tools, axes=3)  # (3 sides, inputs)
        operator = self._tool_velocity(jacobians, a64)
        # Each candidate moves its tool gradient_step further over the chunk than the
        # operator's command would: the scale the value's slope is read at.
        offsets = (c.gradient_step / dynamics.seconds) * self._candidates  # (C, 3 sides) m/s
        delta = dynamics.seconds * ((operator[None] + offsets) @ steps)
        x = s64[goal.inputs]
        change, spread = dynamics.predict(np.repeat(x[None], len(delta), axis=0), delta)
        value = goal.success_of_inputs(x[None] + change) - c.lookahead_pessimism * spread
        if not np.isfinite(value).all():
            return score, failure, {}, correction  # a broken model asks for nothing
        weights = np.exp((value - value.max()) / c.lookahead_temperature)
        velocity = (weights / weights.sum()) @ offsets
        chosen = {side: velocity[3 * i : 3 * i + 3] for i, side in enumerate(SIDES)}
        for side, v in chosen.items():
            if v.any():
                correction[self._slices[side]] += self._least(jacobians[side][1], v)
        return score, failure, chosen, correction

    def evaluate(
        self, s: np.ndarray, a: np.ndarray, failure: bool = True, direction: str = "actor"
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
        """The model's score of ``a``; with ``model``, ``a`` plus the correction."""
        if direction != DIRECTION:
            return self.model.evaluate(s, a, failure, direction)
        return super().evaluate(s, a, failure, "value_gradient")
