"""Critic (two Q heads and an auxiliary failure head) and actor, with the dataset's
normalisation stored inside them."""

from __future__ import annotations

import itertools
import math

import torch
from torch import nn

from teleguide.learn.config import PRIOR_STD_RANGE


def mlp(inputs: int, hidden: int, depth: int, outputs: int) -> nn.Sequential:
    """``depth`` ReLU layers of ``hidden`` units, then a linear output."""
    layers: list[nn.Module] = []
    width = inputs
    for _ in range(depth):
        layers += [nn.Linear(width, hidden), nn.ReLU()]
        width = hidden
    layers.append(nn.Linear(width, outputs))
    return nn.Sequential(*layers)


class Normalizer(nn.Module):
    """Observation standardisation and the action box ``[low, high]`` (buffers, saved
    with the weights)."""

    # Buffers registered in __init__; declared here because ``nn.Module.__getattr__``
    # types them as ``Tensor | Module``.
    obs_mean: torch.Tensor
    obs_std: torch.Tensor
    obs_low: torch.Tensor
    obs_high: torch.Tensor
    act_low: torch.Tensor
    act_high: torch.Tensor

    def __init__(self, obs_dim: int, act_dim: int) -> None:
        super().__init__()
        self.register_buffer("obs_mean", torch.zeros(obs_dim))
        self.register_buffer("obs_std", torch.ones(obs_dim))
        self.register_buffer("obs_low", torch.full((obs_dim,), -torch.inf))
        self.register_buffer("obs_high", torch.full((obs_dim,), torch.inf))
        self.register_buffer("act_low", -torch.ones(act_dim))
        self.register_buffer("act_high", torch.ones(act_dim))

    def fit(self, observations: torch.Tensor, actions: torch.Tensor, margin: float = 0.05):
        """Statistics of the training data; the action box is its range widened by
        ``margin`` of the span on each side."""
        self.obs_mean.copy_(observations.mean(0))
        self.obs_std.copy_(observations.std(0).clamp_min(1e-3))
        self.obs_low.copy_(observations.min(0).values)
        self.obs_high.copy_(observations.max(0).values)
        low, high = actions.min(0).values, actions.max(0).values
        span = (high - low).clamp_min(1e-3)
        self.act_low.copy_(low - margin * span)
        self.act_high.copy_(high + margin * span)

    def obs(self, s: torch.Tensor) -> torch.Tensor:
        """Standardised observation, clipped to the training range first."""
        s = torch.maximum(torch.minimum(s, self.obs_high), self.obs_low)
        return (s - self.obs_mean) / self.obs_std

    def act(self, a: torch.Tensor) -> torch.Tensor:
        """Action in box units: ``[low, high] -> [-1, 1]`` (clipped to the box)."""
        a = torch.maximum(torch.minimum(a, self.act_high), self.act_low)
        return 2.0 * (a - self.act_low) / (self.act_high - self.act_low) - 1.0

    def unact(self, u: torch.Tensor) -> torch.Tensor:
        """Box units back to an action."""
        return self.act_low + 0.5 * (u + 1.0) * (self.act_high - self.act_low)


class FailureEnsemble(nn.Module):
    """``members`` failure classifiers ``g_m(s, u)`` (logits of ``p^(H)``), each on a trunk
    of its own, all evaluated as one batched product per layer. Trained on bootstrap
    resamples of the episodes, they agree where the data is dense and spread apart where
    it is thin (Osband et al. 2016; Lakshminarayanan et al. 2017)."""

    def __init__(self, inputs: int, hidden: int, depth: int, members: int) -> None:
        super().__init__()
        widths = [inputs, *([hidden] * depth), 1]
        self.weights, self.biases = nn.ParameterList(), nn.ParameterList()
        for fan_in, fan_out in itertools.pairwise(widths):
            bound = fan_in**-0.5  # nn.Linear's default initialisation, per member
            self.weights.append(nn.Parameter(torch.empty(members, fan_in, fan_out)))
            self.biases.append(nn.Parameter(torch.empty(members, 1, fan_out)))
            nn.init.uniform_(self.weights[-1], -bound, bound)
            nn.init.uniform_(self.biases[-1], -bound, bound)
        self.members = members

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Logits ``(members, batch)`` for inputs ``(batch, inputs)``."""
        h = x.unsqueeze(0).expand(self.members, -1, -1)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = torch.baddbmm(b, h, w)
            if i < last:
                h = torch.relu(h)
        return h.squeeze(-1)


class Critic(nn.Module):
    """``Q1, Q2`` on separate trunks over ``(s, a)`` (normalised inside), bounded to
    ``+-q_bound``; the failure head reads the first trunk's last hidden layer. With
    ``ensemble`` members, a :class:`FailureEnsemble` beside them; with ``value``, a state
    value ``V(s)`` on a trunk of its own (the baseline of the advantage-weighted actor)."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: int,
        depth: int,
        q_bound: float,
        ensemble: int = 0,
        value: bool = False,
    ):
        super().__init__()
        self.q_bound = float(q_bound)
        self.trunk1 = mlp(obs_dim + act_dim, hidden, depth - 1, hidden)
        self.trunk2 = mlp(obs_dim + act_dim, hidden, depth - 1, hidden)
        self.head1, self.head2 = nn.Linear(hidden, 1), nn.Linear(hidden, 1)
        self.fail_head = nn.Linear(hidden, 1)
        self.ensemble = (
            FailureEnsemble(obs_dim + act_dim, hidden, depth - 1, ensemble) if ensemble else None
        )
        self.value = mlp(obs_dim, hidden, depth, 1) if value else None

    def state_value(self, s: torch.Tensor) -> torch.Tensor:
        """``V(s)`` for normalised observations, bounded to ``+-q_bound`` as Q is."""
        if self.value is None:
            raise ValueError("this critic has no state value (LearnConfig.actor_objective q)")
        b = self.q_bound
        return b * torch.tanh(self.value(s).squeeze(-1) / b)

    def members(self, s: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """The ensemble's failure logits ``(members, batch)``."""
        if self.ensemble is None:
            raise ValueError("this critic has no failure ensemble (LearnConfig.ensemble is 0)")
        return self.ensemble(torch.cat([s, u], dim=-1))

    def forward(self, s: torch.Tensor, u: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """``Q1, Q2, failure logit`` for normalised observation ``s`` and action ``u``
        (box units)."""
        x = torch.cat([s, u], dim=-1)
        h1 = torch.relu(self.trunk1(x))
        h2 = torch.relu(self.trunk2(x))
        b = self.q_bound
        q1 = b * torch.tanh(self.head1(h1).squeeze(-1) / b)
        q2 = b * torch.tanh(self.head2(h2).squeeze(-1) / b)
        return q1, q2, self.fail_head(h1).squeeze(-1)


class Actor(nn.Module):
    """``pi(s)`` in box units, inside ``[-1, 1]`` (the action limits) by a tanh."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: int, depth: int) -> None:
        super().__init__()
        self.net = mlp(obs_dim, hidden, depth, act_dim)

    def forward(self, s: torch.Tensor) -> torch.Tensor:
        """Action in box units for normalised observation ``s``."""
        return torch.tanh(self.net(s))


class BehaviourPrior(nn.Module):
    """A diagonal Gaussian over the data's chunk actions, ``N(mu(s), sigma(s)^2)`` in box
    units, and ``candidates`` fixed standard-normal draws: what the chunk direction
    re-ranks is ``clip(mu + sigma eps_n, -1, 1)``, the same draws every tick (the
    real-time path needs no random numbers, and a test can replay it)."""

    noise: torch.Tensor  # (candidates, act_dim), a buffer saved with the weights

    def __init__(self, obs_dim: int, act_dim: int, hidden: int, depth: int, candidates: int):
        super().__init__()
        self.act_dim = act_dim
        self.net = mlp(obs_dim, hidden, depth, 2 * act_dim)
        generator = torch.Generator().manual_seed(candidates)
        self.register_buffer("noise", torch.randn(candidates, act_dim, generator=generator))

    def forward(self, s: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``mu(s)`` (inside the box) and ``log sigma(s)`` for normalised ``s``."""
        out = self.net(s)
        mean, raw = out[..., : self.act_dim], out[..., self.act_dim :]
        low, high = math.log(PRIOR_STD_RANGE[0]), math.log(PRIOR_STD_RANGE[1])
        return torch.tanh(mean), low + (high - low) * torch.sigmoid(raw)


class ChunkCritic(nn.Module):
    """Two success classifiers over ``(s, u_bar)`` on trunks of their own: logits of the
    probability that the episode succeeds when its next chunk is ``u_bar``. Logits, not
    bounded values: a score near certainty still ranks two manoeuvres apart."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: int, depth: int) -> None:
        super().__init__()
        self.trunk1 = mlp(obs_dim + act_dim, hidden, depth - 1, hidden)
        self.trunk2 = mlp(obs_dim + act_dim, hidden, depth - 1, hidden)
        self.head1, self.head2 = nn.Linear(hidden, 1), nn.Linear(hidden, 1)

    def forward(self, s: torch.Tensor, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Both heads' success logits for normalised ``s`` and box-unit ``u``."""
        x = torch.cat([s, u], dim=-1)
        h1, h2 = torch.relu(self.trunk1(x)), torch.relu(self.trunk2(x))
        return self.head1(h1).squeeze(-1), self.head2(h2).squeeze(-1)


class ChunkDirection(nn.Module):
    """The chunk direction's networks (:mod:`teleguide.learn.chunk`): a success critic
    over chunk actions (the mean command over the next K frames) and the behaviour prior
    whose draws it ranks."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: int, depth: int, candidates: int):
        super().__init__()
        self.critic = ChunkCritic(obs_dim, act_dim, hidden, depth)
        self.prior = BehaviourPrior(obs_dim, act_dim, hidden, depth, candidates)

    def candidates(self, s: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """``(B, 2 + candidates, A)``: the operator's command ``u``, the prior's mean, then
        its draws, in box units, for normalised ``s``."""
        mean, log_std = self.prior(s)
        draws = mean[:, None, :] + log_std.exp()[:, None, :] * self.prior.noise
        return torch.cat([u[:, None, :], mean[:, None, :], draws.clamp(-1.0, 1.0)], 1)

    def choose(self, s: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """The candidate the critic scores highest, ``(B, A)`` in box units."""
        c = self.candidates(s, u)
        s_rep = s[:, None, :].expand(-1, c.shape[1], -1)
        best = torch.minimum(*self.critic(s_rep, c)).argmax(1)
        return c[torch.arange(len(c)), best]


class Model(nn.Module):
    """Everything a checkpoint holds: normaliser, critic, actor, and (with
    ``chunk_candidates``) the chunk direction."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: int,
        depth: int,
        q_bound: float,
        ensemble: int = 0,
        value: bool = False,
        chunk_candidates: int = 0,
    ):
        super().__init__()
        self.obs_dim, self.act_dim = obs_dim, act_dim
        self.norm = Normalizer(obs_dim, act_dim)
        self.critic = Critic(obs_dim, act_dim, hidden, depth, q_bound, ensemble, value)
        self.actor = Actor(obs_dim, act_dim, hidden, depth)
        # Built last, so that the critic and actor start from the same weights with it
        # or without it.
        self.chunk = (
            ChunkDirection(obs_dim, act_dim, hidden, depth, chunk_candidates)
            if chunk_candidates
            else None
        )

    @torch.no_grad()
    def score(self, s: torch.Tensor, a: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Raw observations and actions -> ``min(Q1, Q2)`` and the failure probability."""
        q1, q2, logit = self.critic(self.norm.obs(s), self.norm.act(a))
        return torch.minimum(q1, q2), torch.sigmoid(logit)

    @torch.no_grad()
    def heads(
        self, s: torch.Tensor, a: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Raw observations and actions -> ``Q1``, ``Q2`` and the failure probability."""
        q1, q2, logit = self.critic(self.norm.obs(s), self.norm.act(a))
        return q1, q2, torch.sigmoid(logit)

    @torch.no_grad()
    def member_probabilities(self, s: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        """Raw observations and actions -> each ensemble member's failure probability,
        ``(members, batch)``."""
        return torch.sigmoid(self.critic.members(self.norm.obs(s), self.norm.act(a)))

    @torch.no_grad()
    def act(self, s: torch.Tensor) -> torch.Tensor:
        """Raw observation -> the actor's action."""
        return self.norm.unact(self.actor(self.norm.obs(s)))

    @torch.no_grad()
    def choose(self, s: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        """Raw observation and operator command -> the chunk direction's action."""
        if self.chunk is None:
            raise ValueError("this model has no chunk direction (LearnConfig.chunk_frames is 0)")
        return self.norm.unact(self.chunk.choose(self.norm.obs(s), self.norm.act(a)))
