"""The look-ahead model learns what contact adds to the rigid motion, and the ``model``
direction moves each tool toward where the goal value rises ahead."""

from __future__ import annotations

import shutil
from dataclasses import replace

import numpy as np
import pytest
from tests.learn.test_value_gradient import (
    BASES,
    GAINS,
    KIN,
    N_STATE,
    NAMES,
    OffsetValue,
    _offset_goal_value,
    _peg_velocity,
    _state,
)

from teleguide.arms import SIDES
from teleguide.assist.guidance import GuidanceConfig
from teleguide.data.goal_frames import quat_matrix
from teleguide.errors import CheckpointError, ConfigError
from teleguide.learn.dynamics import train_dynamics
from teleguide.learn.export import GoalDynamics, NumpyModel
from teleguide.learn.lookahead import DIRECTION, Lookahead
from teleguide.learn.value_gradient import ValueGradient

INPUTS = [N_STATE + NAMES.index(f"peg@socket.{a}") for a in "xyz"]


def _blocked(x: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """A rim at z = 0: the part goes where it is carried, but no lower than the rim."""
    return np.maximum(x + delta, np.array([-np.inf, -np.inf, 0.0])) - x


def test_the_look_ahead_model_learns_what_the_rim_stops(tmp_path):
    rng = np.random.default_rng(0)
    x = rng.uniform([-0.02, -0.02, 0.0], [0.02, 0.02, 0.04], size=(4000, 3))
    delta = rng.normal(0.0, 0.01, size=(4000, 3))
    train_dynamics(x, delta, _blocked(x, delta), np.array(INPUTS), tmp_path, 10, 0.4, 1500)
    model = GoalDynamics.load(tmp_path)
    assert model is not None and model.seconds == 0.4 and list(model.inputs) == INPUTS
    probe_x = np.array([[0.0, 0.0, 0.002], [0.01, -0.01, 0.03]])
    probe_delta = np.array([[0.0, 0.0, -0.015], [0.005, 0.0, -0.01]])
    change, spread = model.predict(probe_x, probe_delta)
    truth = _blocked(probe_x, probe_delta)
    np.testing.assert_allclose(change, truth, atol=2.5e-3)  # the rim stops the first
    assert change[0, 2] > -0.005 and (spread >= 0).all()


def test_a_corrupt_look_ahead_model_is_named(tmp_path):
    (tmp_path / "dynamics.safetensors").write_bytes(b"not a safetensors file")
    (tmp_path / "dynamics.json").write_text('{"inputs": [1], "frames": 10, "seconds": 0.4}')
    with pytest.raises(CheckpointError, match=r"dynamics\.safetensors: not a look-ahead model"):
        GoalDynamics.load(tmp_path)


def _rigid(members: int = 2, hidden: int = 4) -> GoalDynamics:
    """A look-ahead model whose residual is zero: the parts go where they are carried."""
    w = {
        "x_mean": np.zeros(3),
        "x_std": np.ones(3),
        "delta_std": np.ones(3),
        "residual_std": np.ones(3),
    }
    for m in range(members):
        w |= {
            f"net{m}.0.weight": np.ones((hidden, 6)),
            f"net{m}.0.bias": np.zeros(hidden),
            f"net{m}.2.weight": np.ones((hidden, hidden)),
            f"net{m}.2.bias": np.zeros(hidden),
            f"net{m}.4.weight": np.zeros((3, hidden)),
            f"net{m}.4.bias": np.zeros(3),
        }
    return GoalDynamics(w, INPUTS, 10, 0.4)


@pytest.mark.parametrize("offset", [(0.012, -0.008), (-0.02, 0.004)])
def test_the_model_direction_closes_the_offset_the_goal_value_reads(offset):
    goal = _offset_goal_value(INPUTS)
    config = GuidanceConfig(direction=DIRECTION)
    direction = Lookahead(OffsetValue(), NAMES, BASES, GAINS, config, KIN, goal, _rigid())
    s = _state(offset)
    _, _, chosen, correction = direction.step(s, np.zeros(16))
    assert set(chosen) == set(SIDES)
    v = _peg_velocity(correction)
    socket_q = s[N_STATE + np.array([NAMES.index(f"socket.q{c}") for c in "wxyz"])]
    wanted = -(quat_matrix(socket_q) @ [*offset, 0.0])
    assert v[:2] @ wanted[:2] / (np.linalg.norm(v[:2]) * np.linalg.norm(wanted[:2])) > 0.9
    _, _, suggested = direction.evaluate(s[None], np.zeros((1, 16)), direction=DIRECTION)
    np.testing.assert_allclose(suggested[0], correction)
    assert DIRECTION in direction.directions


def test_the_model_direction_needs_its_look_ahead_model():
    goal = _offset_goal_value(INPUTS)
    config = GuidanceConfig(direction=DIRECTION)
    with pytest.raises(ConfigError, match="no look-ahead model"):
        Lookahead(OffsetValue(), NAMES, BASES, GAINS, config, KIN, goal, None)


def test_free_motion_carries_the_held_peg_with_its_tool():
    """The right tool moved at v for 0.4 s moves the peg by 0.4 v, read in the socket's
    frame; the socket hand's motion moves it the other way."""
    goal = _offset_goal_value(INPUTS)
    config = replace(GuidanceConfig(direction="value_gradient"), gradient_value="goal")
    direction = ValueGradient(OffsetValue(), NAMES, BASES, GAINS, config, KIN, goal)
    s = _state((0.0, 0.0))
    v = np.array([0.01, -0.02, 0.005])
    a = np.zeros(16)
    right = direction._slices["right"]
    a[right] = direction._least(KIN.jacobian(s[direction._follower["right"]]), v)
    socket_q = s[N_STATE + np.array([NAMES.index(f"socket.q{c}") for c in "wxyz"])]
    moved = direction.free_motion(s, a, 0.4)
    np.testing.assert_allclose(moved, quat_matrix(socket_q).T @ (0.4 * v), atol=1e-6)


def test_a_checkpoint_fits_its_look_ahead_model(tiny_model, tiny_learn, tmp_path):
    """teleguide train with --dynamics-steps: dynamics.safetensors beside the checkpoint,
    loaded with it, and the model direction runs on it."""
    from teleguide.sim.lookahead import fit_lookahead
    from teleguide.sim.rollout import with_direction
    from teleguide.sim.tasks import get_task

    model_dir = tmp_path / "model"
    shutil.copytree(tiny_model, model_dir)
    meta = fit_lookahead(model_dir, tiny_learn(dynamics_steps=20))
    assert meta["examples"] > 0 and meta["unexplained_rigid"] >= 0
    model = NumpyModel.load(model_dir)
    assert model.dynamics is not None and model.dynamics.frames == 3
    direction = with_direction(model, get_task("peg_insert"), GuidanceConfig(direction=DIRECTION))
    s = np.zeros((1, model.obs_dim))
    _, _, a = direction.evaluate(s, np.zeros((1, model.act_dim)), direction=DIRECTION)
    assert np.isfinite(a).all()
