"""A corrective direction from interventions: what the expert who took over commanded.

The takeover model (:mod:`teleguide.learn.intervention`) says how fast an expert who
took the leaders over moves the parts relative to their goals, from where they are. The
correction is the difference between that and what the operator's own command does,
both in the goal-frame positions, mapped back to the tools through the kinematics and
the grasp the value gradient uses (:mod:`teleguide.learn.value_gradient`)::

    x         = the goal-frame positions               (the goal value's inputs)
    u_expert  = f(x)                                   (the takeover model, m/s)
    u_ref     = g(x), the operators' fitted mean there  (takeover_reference "operators"),
                their rigid velocity under a_tele       ("command": ValueGradient.free_motion)
                or 0                                    ("none": the expert's command alone)
    v         = argmin_v ||M^T v - (u_expert - u_ref)||,  M = each tool's unit steps
    a_assist  = a_tele + J_p^+ v_side, v_side capped at gradient_cap

with the vertical kept (``takeover_vertical``): an expert who holds a misaligned peg up
while it steers is the hold-back too. Where the operators do what the expert did, the
correction vanishes; where no part is near its goal, it asks for nothing. NumPy only.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import replace

import numpy as np

from teleguide.arms import SIDES
from teleguide.assist.guidance import GuidanceConfig
from teleguide.assist.model import AssistModel
from teleguide.errors import ConfigError
from teleguide.learn.export import GoalValue, TakeoverMotion
from teleguide.learn.value_gradient import ACROSS, ValueGradient
from teleguide.robot.kinematics import ArmKinematics

DIRECTION = "intervention"


class Takeover(ValueGradient):
    """An :class:`AssistModel` with the ``intervention`` direction added to ``model``'s
    (the arguments are :class:`ValueGradient`'s, and the takeover model ``takeover``)."""

    def __init__(
        self,
        model: AssistModel,
        environment_names: Sequence[str],
        bases: Mapping[str, np.ndarray],
        leader_gains: Mapping[str, np.ndarray],
        config: GuidanceConfig,
        kinematics: ArmKinematics | None,
        goal_value: GoalValue | None,
        takeover: TakeoverMotion | None,
    ) -> None:
        if goal_value is None or takeover is None:
            raise ConfigError(
                "guidance direction 'intervention' needs the model's goal value and takeover "
                "model (goal_value.safetensors and takeover.safetensors, written by teleguide "
                "train on a dataset collected with --intervene expert); this model has "
                f"{'no goal value' if goal_value is None else 'no takeover model'}"
            )
        if list(takeover.inputs) != list(goal_value.inputs):
            raise ConfigError("the takeover model and the goal value read different inputs")
        super().__init__(
            model,
            environment_names,
            bases,
            leader_gains,
            replace(config, gradient_value="goal", gradient_hold_back=False),
            kinematics,
            goal_value,
        )
        self.takeover = takeover
        self.directions = (*model.directions, DIRECTION)

    def step(
        self, s: np.ndarray, a: np.ndarray
    ) -> tuple[float, float | None, dict[str, np.ndarray], np.ndarray]:
        """At one raw observation ``s`` and command ``a``: the critic's score and the
        failure probability of ``(s, a)``, each tool's velocity offset toward the expert's
        (m/s, world; empty where the goal value does not cover ``s``), and the
        joint-velocity correction."""
        c, goal = self.config, self.goal_value
        assert goal is not None  # checked at construction
        s64, a64 = np.asarray(s, dtype=np.float64), np.asarray(a, dtype=np.float64)
        score, failure = self._score(s64, a64)
        correction = np.zeros(self.act_dim)
        if not goal.covers(s64[None])[0]:
            return score, failure, {}, correction
        jacobians = self._tools(s64)
        tools = {side: position for side, (position, _) in jacobians.items()}
        steps = self._goal_steps(s64, tools, axes=3)  # (3 sides, inputs)
        if not steps.any():
            return score, failure, {}, correction  # no hand holds a part or its goal
        x = s64[goal.inputs][None]
        wanted = self.takeover.velocity(x)[0]
        if c.takeover_reference == "operators":
            operator = self.takeover.operators(x)[0]
        elif c.takeover_reference == "command":
            operator = self._tool_velocity(jacobians, a64) @ steps
        else:
            operator = np.zeros_like(wanted)
        velocity = np.linalg.lstsq(steps.T, wanted - operator, rcond=None)[0]
        if not np.isfinite(velocity).all():
            return score, failure, {}, correction  # a broken model asks for nothing
        chosen = {}
        for i, side in enumerate(SIDES):
            v = velocity[3 * i : 3 * i + 3]
            if not c.takeover_vertical:
                v = v * ACROSS
            norm = math.sqrt(float(v @ v))
            if norm > c.gradient_cap:
                v = v * (c.gradient_cap / norm)
            chosen[side] = v
            if norm > 0.0:
                correction[self._slices[side]] += self._least(jacobians[side][1], v)
        return score, failure, chosen, correction

    def evaluate(
        self, s: np.ndarray, a: np.ndarray, failure: bool = True, direction: str = "actor"
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
        """The model's score of ``a``; with ``intervention``, ``a`` plus the correction."""
        if direction != DIRECTION:
            return self.model.evaluate(s, a, failure, direction)
        return super().evaluate(s, a, failure, "value_gradient")
