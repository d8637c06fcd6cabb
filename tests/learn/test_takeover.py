"""The takeover model learns what the expert who took over commanded, and the
``intervention`` direction moves each tool from the operator's command toward it."""

from __future__ import annotations

import shutil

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

from teleguide.assist.guidance import GuidanceConfig
from teleguide.data.goal_frames import quat_matrix
from teleguide.data.reader import load_dataset
from teleguide.data.transitions import build_transitions
from teleguide.errors import CheckpointError, ConfigError, DatasetError
from teleguide.learn.export import NumpyModel, TakeoverMotion
from teleguide.learn.intervention import intervened, iwr_weights, train_takeover
from teleguide.learn.takeover import DIRECTION, Takeover

INPUTS = [N_STATE + NAMES.index(f"peg@socket.{a}") for a in "xyz"]


@pytest.mark.parametrize("share", [0.05, 0.3, 0.6])
def test_iwr_weighs_the_takeover_frames_as_much_as_the_rest(share):
    taken = np.random.default_rng(1).uniform(size=1000) < share
    w = iwr_weights(taken, "iwr")
    assert (w >= 1).all()
    if taken.mean() < 0.5:  # the fewer takeover frames weigh as much as the others
        assert w[taken].sum() == pytest.approx(w[~taken].sum())
    assert (iwr_weights(taken, "hg_dagger") == taken).all()  # the takeovers alone


def _examples(n: int = 3000):
    """Operators going down wherever the peg is; an expert, where it took over (the peg
    more than 5 mm off), steering it back across at 2 / s of its offset."""
    rng = np.random.default_rng(0)
    x = rng.uniform([-0.02, -0.02, 0.0], [0.02, 0.02, 0.04], size=(n, 3))
    taken = np.hypot(x[:, 0], x[:, 1]) > 0.005
    v = np.tile([0.0, 0.0, -0.02], (n, 1))
    v[taken, :2] = -2.0 * x[taken, :2]
    v[taken, 2] = 0.0
    return x, v, taken


@pytest.fixture(scope="module")
def takeover(tmp_path_factory, tiny_learn):
    out = tmp_path_factory.mktemp("takeover")
    x, v, taken = _examples()
    meta = train_takeover(x, v, taken, np.array(INPUTS), out, tiny_learn(takeover_steps=600))
    assert meta["takeover_examples"] == int(taken.sum()) and meta["weighting"] == "iwr"
    loaded = TakeoverMotion.load(out)
    assert loaded is not None and list(loaded.inputs) == INPUTS
    return loaded


def test_the_takeover_model_learns_the_experts_steering_and_the_operators_descent(takeover):
    probe = np.array([[0.015, -0.01, 0.02], [-0.012, 0.0, 0.01]])
    v = takeover.velocity(probe)
    steer = -2.0 * probe[:, :2]
    cosine = (v[:, :2] * steer).sum(1) / (np.linalg.norm(v[:, :2], axis=1) * np.hypot(*steer.T))
    assert (cosine > 0.9).all()
    near = np.array([[0.001, 0.0, 0.02], [0.0, -0.002, 0.01]])  # where the operators act
    np.testing.assert_allclose(takeover.operators(near), [[0.0, 0.0, -0.02]] * 2, atol=4e-3)


@pytest.mark.parametrize("reference", ["none", "operators", "command"])
@pytest.mark.parametrize("offset", [(0.012, -0.008), (-0.015, 0.006)])
def test_the_direction_steers_toward_the_experts_command(takeover, offset, reference):
    """Where the expert steered and the operators went down, every reference steers."""
    goal = _offset_goal_value(INPUTS)
    config = GuidanceConfig(direction=DIRECTION, takeover_reference=reference)
    direction = Takeover(OffsetValue(), NAMES, BASES, GAINS, config, KIN, goal, takeover)
    s = _state(offset)
    _, _, chosen, correction = direction.step(s, np.zeros(16))
    v = _peg_velocity(correction)
    socket_q = s[N_STATE + np.array([NAMES.index(f"socket.q{c}") for c in "wxyz"])]
    wanted = -(quat_matrix(socket_q) @ [*offset, 0.0])
    assert v[:2] @ wanted[:2] / (np.linalg.norm(v[:2]) * np.linalg.norm(wanted[:2])) > 0.9
    for tool in chosen.values():  # each tool's offset within the cap
        assert np.linalg.norm(tool) <= config.gradient_cap + 1e-12
    _, _, suggested = direction.evaluate(s[None], np.zeros((1, 16)), direction=DIRECTION)
    np.testing.assert_allclose(suggested[0], correction)
    assert DIRECTION in direction.directions


def test_an_operator_doing_what_the_expert_did_is_left_alone(takeover):
    """From the command of the moment: where the operator's own command moves the peg as
    the expert's would, nothing is asked beyond the model's small fitting error."""
    goal = _offset_goal_value(INPUTS)
    config = GuidanceConfig(
        direction=DIRECTION, takeover_reference="command", takeover_vertical=True
    )
    direction = Takeover(OffsetValue(), NAMES, BASES, GAINS, config, KIN, goal, takeover)
    s = _state((0.012, -0.008))
    first = direction.step(s, np.zeros(16))[3]
    a = first.copy()  # the operator already commands the correction
    assert np.linalg.norm(direction.step(s, a)[3]) < 0.2 * np.linalg.norm(first)


def test_across_only_keeps_the_vertical_out(takeover):
    goal = _offset_goal_value(INPUTS)
    config = GuidanceConfig(direction=DIRECTION, takeover_reference="operators")
    direction = Takeover(OffsetValue(), NAMES, BASES, GAINS, config, KIN, goal, takeover)
    chosen = direction.step(_state((0.012, -0.008)), np.zeros(16))[2]
    assert all(v[2] == 0.0 for v in chosen.values()) and any(v.any() for v in chosen.values())


def test_the_direction_needs_its_takeover_model():
    goal = _offset_goal_value(INPUTS)
    with pytest.raises(ConfigError, match="no takeover model"):
        Takeover(OffsetValue(), NAMES, BASES, GAINS, GuidanceConfig(), KIN, goal, None)


def test_a_corrupt_takeover_model_is_named(tmp_path):
    (tmp_path / "takeover.safetensors").write_bytes(b"not a safetensors file")
    (tmp_path / "takeover.json").write_text('{"inputs": [1]}')
    with pytest.raises(CheckpointError, match=r"takeover\.safetensors: not a takeover model"):
        TakeoverMotion.load(tmp_path)


def test_a_dataset_without_interventions_is_refused(collected, tiny_learn):
    dataset = load_dataset(collected)
    t = build_transitions(dataset, 25, tiny_learn().observation_keys)
    with pytest.raises(DatasetError, match="--intervene expert"):
        intervened(dataset, t)


def test_train_fits_the_takeover_model_on_a_watched_collection(tmp_path, tiny_learn):
    """teleguide train on a collection with a watcher writes takeover.safetensors beside
    the checkpoint, loaded with it, and the intervention direction runs on it."""
    from teleguide.cli import train
    from teleguide.sim.collect import CollectConfig, collect
    from teleguide.sim.rollout import with_direction
    from teleguide.sim.tasks import get_task

    data = tmp_path / "watched"
    config = CollectConfig(
        "peg_insert", operators="novice", episodes=3, seed=5000, out=data, intervene="expert"
    )
    collect(config, progress=False)
    model_dir = tmp_path / "model"
    train(data, model_dir, tiny_learn(steps=30, save_every=30, takeover_steps=20))
    model = NumpyModel.load(model_dir)
    assert model.takeover is not None
    direction = with_direction(model, get_task("peg_insert"), GuidanceConfig(direction=DIRECTION))
    s = np.zeros((1, model.obs_dim))
    _, _, a = direction.evaluate(s, np.zeros((1, model.act_dim)), direction=DIRECTION)
    assert np.isfinite(a).all()
    copy = tmp_path / "copy"  # the refit beside a copy gives the same bytes
    shutil.copytree(model_dir, copy)
    from teleguide.sim.lookahead import fit_takeover

    fit_takeover(copy, tiny_learn(steps=30, save_every=30, takeover_steps=20))
    assert (copy / "takeover.safetensors").read_bytes() == (
        model_dir / "takeover.safetensors"
    ).read_bytes()


def test_the_latency_benchmark_runs_every_direction(load_benchmark, capsys):
    """A few calls of each policy tick, the intervention direction's among them (its
    synthetic takeover model once lacked the operators' networks); no timing is judged."""
    load_benchmark("assist_latency").main(calls=5)
    out = capsys.readouterr().out
    assert "policy tick p99, the intervention direction:" in out
