"""The chunk direction: its targets, what it learns on a constructed bandit, and its
checkpoint (trained beside the critic and actor, bitwise without changing them)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from teleguide.data.transitions import Transitions
from teleguide.errors import ConfigError
from teleguide.learn.chunk import ChunkLearner, chunk_actions
from teleguide.learn.config import LearnConfig
from teleguide.learn.networks import ChunkDirection, Model


def _transitions(actions: np.ndarray, episodes: list[int], success: list[bool]) -> Transitions:
    n = len(actions)
    episode = np.repeat(np.arange(len(episodes)), episodes)
    frame = np.concatenate([np.arange(k) for k in episodes])
    rewards = np.where(np.repeat(success, episodes), 1.0, -1.0).astype(np.float32)
    zeros = np.zeros(n, np.float32)
    obs = np.zeros((n, 3), np.float32)
    return Transitions(obs, actions, rewards, obs, actions, zeros, zeros, episode, frame)


def test_chunk_actions_are_the_next_frames_mean_cut_at_each_episode_end():
    a = np.arange(7, dtype=np.float32)[:, None]  # episodes [0, 1, 2, 3] and [4, 5, 6]
    t = _transitions(a, [4, 3], [True, False])
    got = chunk_actions(t, 2)[:, 0]
    np.testing.assert_allclose(got, [0.5, 1.5, 2.5, 3.0, 4.5, 5.5, 6.0])
    np.testing.assert_allclose(chunk_actions(t, 1)[:, 0], a[:, 0])  # K = 1: the command
    np.testing.assert_allclose(chunk_actions(t, 10)[:4, 0], [1.5, 2.0, 2.5, 3.0])


def _bandit_choice(steps: int = 400) -> tuple[float, float]:
    """States at random; the chunk is +0.5 or -0.5 on the first axis, equally often, and
    only +0.5 succeeds. Returns the chosen chunk's first entry, mean over new states, from
    an operator command of -0.5, and the prior's mean there."""
    torch.manual_seed(0)
    config = LearnConfig(hidden=64, depth=2, chunk_frames=1, chunk_candidates=8, chunk_lr=3e-3)
    chunk = ChunkDirection(6, 2, 64, 2, config.chunk_candidates)
    g = torch.Generator().manual_seed(1)
    n = 2048
    s = torch.randn(n, 6, generator=g)
    good = torch.rand(n, generator=g) < 0.5
    u = torch.where(good[:, None], 0.5, -0.5) * torch.tensor([1.0, 0.0])
    u = u + 0.1 * torch.randn(n, 2, generator=g)
    data = {"s": s, "u_bar": u, "z": good.float()}
    learner = ChunkLearner(chunk, config)
    for _ in range(steps):
        idx = torch.randint(n, (128,), generator=g)
        terms = learner.update({k: v[idx] for k, v in data.items()})
    assert np.isfinite(terms.critic) and np.isfinite(terms.prior)
    with torch.no_grad():
        s_new = torch.randn(256, 6, generator=g)
        command = torch.tensor([[-0.5, 0.0]]).expand(256, -1)
        chosen = chunk.choose(s_new, command)
        mean, _ = chunk.prior(s_new)
    return float(chosen[:, 0].mean()), float(mean[:, 0].mean())


def test_the_chunk_critic_picks_the_manoeuvre_that_succeeded():
    # The prior is bimodal data fitted by one Gaussian: its mean sits near 0 and its
    # draws reach both modes; the critic ranks the successful side first, over the
    # operator's own failing command.
    chosen, prior_mean = _bandit_choice()
    print(f"chosen {chosen:.3f}, prior mean {prior_mean:.3f}")
    assert abs(prior_mean) < 0.15
    assert chosen > 0.25


@pytest.mark.parametrize("batch", [1, 5])
def test_the_numpy_chunk_direction_is_the_torch_one(batch):
    from teleguide.learn.calibration import Calibration
    from teleguide.learn.export import NumpyModel

    torch.manual_seed(0)
    model = Model(10, 4, 32, 3, 20.0, chunk_candidates=6)
    with torch.no_grad():  # away from the initial weights, so that candidates differ
        for p in model.chunk.parameters():
            p.add_(0.3 * torch.randn_like(p))
    weights = {k: v.numpy() for k, v in model.state_dict().items()}
    numpy_model = NumpyModel(weights, 20.0, Calibration(-20.0, 20.0, 0.5))
    assert numpy_model.directions == ("actor", "chunk", "prior")
    rng = np.random.default_rng(batch)
    s = rng.normal(size=(batch, 10)).astype(np.float32)
    a = (0.5 * rng.normal(size=(batch, 4))).astype(np.float32)
    _, _, pi = numpy_model.evaluate(s, a, direction="chunk")
    expected = model.choose(torch.as_tensor(s), torch.as_tensor(a)).numpy()
    np.testing.assert_allclose(pi, expected, atol=1e-5)
    _, _, prior = numpy_model.evaluate(s, a, direction="prior")
    with torch.no_grad():
        mean = model.norm.unact(model.chunk.prior(model.norm.obs(torch.as_tensor(s)))[0])
    np.testing.assert_allclose(prior, mean.numpy(), atol=1e-5)
    _, _, actor = numpy_model.evaluate(s, a)
    np.testing.assert_allclose(actor, model.act(torch.as_tensor(s)).numpy(), atol=1e-5)
    without = NumpyModel(
        {k: v for k, v in weights.items() if not k.startswith("chunk.")},
        20.0,
        Calibration(-20.0, 20.0, 0.5),
    )
    with pytest.raises(ConfigError, match="has actor"):
        without.evaluate(s, a, direction="chunk")


def test_the_chunk_direction_leaves_the_critic_and_actor_bitwise_as_they_were(
    collected, tmp_path, tiny_learn
):
    from teleguide.learn.checkpoint import load
    from teleguide.learn.export import NumpyModel
    from teleguide.learn.train import train

    plain = tiny_learn(steps=20, log_every=5, save_every=10, chunk_frames=0)
    chunked = replace(plain, chunk_frames=3, chunk_candidates=4, chunk_steps=15)
    train(collected, tmp_path / "plain", plain, progress=False)
    train(collected, tmp_path / "chunk", chunked, progress=False)
    a = load_file(str(tmp_path / "plain" / "model.safetensors"))
    b = load_file(str(tmp_path / "chunk" / "model.safetensors"))
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert {k for k in b if k not in a} and all(k.startswith("chunk.") for k in b if k not in a)
    assert (tmp_path / "chunk" / "chunk_losses.csv").exists()
    model, _, _ = load(tmp_path / "chunk")
    assert model.chunk is not None
    assert NumpyModel.load(tmp_path / "chunk").directions == ("actor", "chunk", "prior")
    # A finished run without it resumes with it: the chunk direction is added after.
    train(collected, tmp_path / "plain", chunked, progress=False)
    c = load_file(str(tmp_path / "plain" / "model.safetensors"))
    assert all(torch.equal(b[k], c[k]) for k in b)


def test_chunk_settings_are_checked():
    for bad in ({"chunk_frames": -1}, {"chunk_candidates": 0}, {"chunk_steps": 0}):
        with pytest.raises(ConfigError, match="chunk"):
            LearnConfig(**bad)
