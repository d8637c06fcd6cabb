"""The critic and actor updates: shapes, boundedness, and what the conservative term does."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from teleguide.errors import ConfigError
from teleguide.learn.config import LearnConfig
from teleguide.learn.cql import CQL, ActorLosses, CriticLosses
from teleguide.learn.networks import Model


def _batch(n: int, obs: int, act: int, seed: int = 0) -> dict[str, torch.Tensor]:
    """States, and data actions on a narrow band of the box (a function of the state)."""
    g = torch.Generator().manual_seed(seed)
    s = torch.randn(n, obs, generator=g)
    u = torch.tanh(s[:, :act]) * 0.3 + 0.05 * torch.randn(n, act, generator=g)
    s2 = s + 0.05 * torch.randn(n, obs, generator=g)
    u2 = torch.tanh(s2[:, :act]) * 0.3
    r = torch.where(s[:, 0] > 0, 1.0, -1.0)
    done = (torch.rand(n, generator=g) < 0.05).float()
    y = (s[:, 1] > 1.0).float()
    return {"s": s, "u": u, "s2": s2, "u2": u2, "r": r, "done": done, "y": y}


@pytest.mark.parametrize(("obs", "act"), [(3, 1), (12, 4), (64, 16)])
def test_update_returns_finite_frozen_losses(obs, act):
    config = LearnConfig(hidden=32, depth=2, n_uniform=3, n_perturbed=2, steps=1)
    learner = CQL(Model(obs, act, 32, 2, config.q_bound), config)
    critic, actor = learner.update(_batch(64, obs, act))
    assert isinstance(critic, CriticLosses) and isinstance(actor, ActorLosses)
    assert all(np.isfinite(v) for v in dataclasses.astuple(critic) + dataclasses.astuple(actor))
    with pytest.raises(dataclasses.FrozenInstanceError):
        critic.total = 0.0
    assert learner.updates == 1


def _train(alpha: float, steps: int = 400) -> tuple[Model, dict]:
    torch.manual_seed(0)
    config = LearnConfig(
        hidden=64,
        depth=2,
        alpha=alpha,
        n_uniform=8,
        n_perturbed=4,
        gamma=0.9,
        target_period=50,
        steps=steps,
        critic_lr=1e-3,
    )
    model = Model(6, 2, 64, 2, config.q_bound)
    learner = CQL(model, config)
    data = _batch(2048, 6, 2)
    g = torch.Generator().manual_seed(1)
    for _ in range(steps):
        idx = torch.randint(2048, (128,), generator=g)
        learner.update({k: v[idx] for k, v in data.items()}, g)
    return model, config


def _gap(model: Model) -> float:
    """Mean Q of data actions minus mean Q of uniform actions, on held-out states."""
    held = _batch(1024, 6, 2, seed=7)
    g = torch.Generator().manual_seed(3)
    uniform = 2 * torch.rand(1024, 2, generator=g) - 1
    with torch.no_grad():
        q_data = torch.minimum(*model.critic(held["s"], held["u"])[:2]).mean()
        q_ood = torch.minimum(*model.critic(held["s"], uniform)[:2]).mean()
    return float(q_data - q_ood)


def test_conservative_term_pushes_out_of_distribution_actions_down():
    conservative, _ = _train(alpha=1.0)
    plain, _ = _train(alpha=0.0)
    gap, plain_gap = _gap(conservative), _gap(plain)
    print(f"Q(data) - Q(uniform): alpha=1 {gap:.3f}, alpha=0 {plain_gap:.3f}")
    assert gap > 0.5
    assert gap > plain_gap + 0.5


def test_actor_stays_inside_the_action_box():
    model, _ = _train(alpha=1.0, steps=50)
    model.norm.act_low.copy_(torch.tensor([-2.0, 0.0]))
    model.norm.act_high.copy_(torch.tensor([2.0, 1.0]))
    a = model.act(100 * torch.randn(256, 6))
    assert (a[:, 0].abs() <= 2.0).all() and ((a[:, 1] >= 0) & (a[:, 1] <= 1)).all()


def test_bad_configs_are_rejected():
    for kwargs in (
        {"gamma": 1.0},
        {"alpha": -1},
        {"n_uniform": 0, "n_perturbed": 0},
        {"polyak": 1.0},
        {"heldout_fraction": 0.0},
        {"actor_objective": "ddpg"},
        {"awr_temperature": 0.0},
        {"awr_expectile": 1.0},
    ):
        with pytest.raises(ConfigError):
            LearnConfig(**kwargs)


def _bandit(n: int, act: int, seed: int = 0) -> dict[str, torch.Tensor]:
    """One-step episodes: from each state the data hold a good action (+0.5 on every
    axis, success) and a bad one (-0.5, failure), equally often."""
    g = torch.Generator().manual_seed(seed)
    s = torch.randn(n, 6, generator=g)
    good = torch.rand(n, generator=g) < 0.5
    u = torch.where(good[:, None], 0.5, -0.5).expand(n, act).clone()
    r = torch.where(good, 1.0, -1.0)
    ones = torch.ones(n)
    return {"s": s, "u": u, "s2": s, "u2": u, "r": r, "done": ones, "y": (~good).float()}


def _awr_actor_mean(temperature: float, steps: int = 300) -> float:
    torch.manual_seed(0)
    config = LearnConfig(
        hidden=64,
        depth=2,
        alpha=0.0,
        n_uniform=1,
        n_perturbed=0,
        target_period=20,
        critic_lr=1e-3,
        actor_lr=1e-3,
        actor_objective="awr",
        awr_temperature=temperature,
        awr_expectile=0.5,
    )
    model = Model(6, 2, 64, 2, config.q_bound, value=True)
    learner = CQL(model, config)
    data = _bandit(2048, 2)
    g = torch.Generator().manual_seed(1)
    for _ in range(steps):
        idx = torch.randint(2048, (128,), generator=g)
        critic, actor = learner.update({k: v[idx] for k, v in data.items()}, g)
    assert np.isfinite(critic.value) and critic.value > 0 and np.isfinite(actor.q_term)
    with torch.no_grad():
        return float(model.actor(_bandit(512, 2, seed=5)["s"]).mean())


def test_the_advantage_weighted_actor_follows_the_actions_that_succeeded():
    # A = Q - V is about +1 for the good action and -1 for the bad one: at T = 1 the good
    # one weighs e^2 times more, and the regression's mean moves toward +0.5 (to 0.38);
    # at a temperature so high that every weight is alike it is behaviour cloning (0).
    weighted, cloned = _awr_actor_mean(1.0), _awr_actor_mean(1e4)
    print(f"actor mean: T=1 {weighted:.3f}, T=1e4 {cloned:.3f}")
    assert weighted > 0.25 and abs(cloned) < 0.1


def test_the_awr_actor_needs_a_state_value():
    config = LearnConfig(hidden=16, depth=2, actor_objective="awr")
    with pytest.raises(ConfigError, match="state value"):
        CQL(Model(4, 2, 16, 2, config.q_bound), config)
