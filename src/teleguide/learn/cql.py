"""Algorithm 1: the conservative success-score critic, then the success-guided actor.

Batches hold normalised observations ``s``, ``s2`` and actions in box units ``u``
(the data action) and ``u2`` (the dataset's next action), rewards ``r``, terminal
flags ``done``, the short-horizon failure labels ``y`` and, with a failure ensemble, each
member's bootstrap weight of the transition's episode ``w`` (B, M).

Critic, per Q head k::

    y_t     = r + gamma * (1 - done) * min_k Qbar_k(s2, u2)       (SARSA target, no max)
    L_bell  = (Q_k(s, u) - y_t)^2
    L_cons  = logsumexp_a Q_k(s, a) - Q_k(s, u)                   (importance sampled)
    L_fail  = BCE(sigmoid(g(s, u)), y)
    L_ens   = mean_m sum_b w_bm BCE(sigmoid(g_m(s, u)), y) / sum_b w_bm   (with an ensemble)
    L_V     = |tau - 1(d < 0)| d^2,  d = min_k Qbar_k(s, u) - V(s)   (with the awr actor)
    L       = L_bell + alpha * L_cons + lambda_fail * (L_fail + L_ens) + L_V

Actor, ``actor_objective`` "q" (the paper's)::

    L_pi = -Q(s, pi(s)) / mean|Q| + lambda_anchor ||pi(s) - u||^2 + beta ||pi(s)||^2

or "awr" (advantage-weighted regression on the data actions)::

    w    = min(exp((min_k Q_k(s, u) - V(s)) / T), w_max)
    L_pi = sum_b w_b ||pi(s_b) - u_b||^2 / sum_b w_b + beta ||pi(s)||^2
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import torch
from torch.nn import functional

from teleguide.errors import ConfigError
from teleguide.learn.config import LearnConfig
from teleguide.learn.networks import Model


def _item(x: torch.Tensor) -> float:
    return x.detach().float().item()


@dataclass(frozen=True)
class CriticLosses:
    """One critic update's terms (floats, for the log)."""

    total: float
    bellman: float
    conservative: float
    fail: float
    q_data: float  # mean Q(s, a_data)
    q_sampled: float  # mean Q over the sampled (mostly out-of-distribution) actions
    ensemble_fail: float  # the failure ensemble's bootstrap-weighted BCE (0 without one)
    value: float  # V's expectile loss (0 without the awr actor)


@dataclass(frozen=True)
class ActorLosses:
    """One actor update's terms."""

    total: float
    q_term: float  # the direction: -Q / mean|Q| (q), or the weighted regression (awr)
    anchor: float  # ||pi - u||^2, unweighted
    regulariser: float


class CQL:
    """Critic and actor updates for a :class:`Model`, with the target critic."""

    def __init__(self, model: Model, config: LearnConfig) -> None:
        if (config.actor_objective == "awr") != (model.critic.value is not None):
            raise ConfigError(
                f"actor_objective {config.actor_objective!r} needs a critic "
                f"{'with' if config.actor_objective == 'awr' else 'without'} a state value"
            )
        self.model, self.config = model, config
        self.target = copy.deepcopy(model.critic).requires_grad_(False)
        self.critic_opt = torch.optim.Adam(model.critic.parameters(), lr=config.critic_lr)
        self.actor_opt = torch.optim.Adam(model.actor.parameters(), lr=config.actor_lr)
        self.updates = 0

    def _sampled_actions(self, u: torch.Tensor, generator: torch.Generator | None):
        """Uniform actions over the box and perturbed data actions, with the log
        density each was drawn with: shapes (B, N, A) and (B, N)."""
        c = self.config
        batch, dim = u.shape
        uniform = torch.rand(batch, c.n_uniform, dim, generator=generator, device=u.device)
        uniform = 2.0 * uniform - 1.0
        log_uniform = torch.full((batch, c.n_uniform), -dim * math.log(2.0), device=u.device)
        noise = torch.randn(batch, c.n_perturbed, dim, generator=generator, device=u.device)
        perturbed = (u[:, None, :] + c.perturb_std * noise).clamp(-1.0, 1.0)
        log_normal = (
            -0.5 * noise.pow(2) - math.log(c.perturb_std) - 0.5 * math.log(2 * math.pi)
        ).sum(-1)
        return torch.cat([uniform, perturbed], 1), torch.cat([log_uniform, log_normal], 1)

    def critic_loss(self, batch: dict[str, torch.Tensor], generator=None):
        """The critic objective and its terms."""
        c, critic = self.config, self.model.critic
        s, u = batch["s"], batch["u"]
        q1, q2, fail_logit = critic(s, u)
        with torch.no_grad():
            t1, t2, _ = self.target(batch["s2"], batch["u2"])
            y = batch["r"] + c.gamma * (1.0 - batch["done"]) * torch.minimum(t1, t2)
            y = y.clamp(-c.q_bound, c.q_bound)
        y = y.float()
        bellman = functional.mse_loss(q1.float(), y) + functional.mse_loss(q2.float(), y)

        actions, log_density = self._sampled_actions(u, generator)
        n = actions.shape[1]
        s_rep = s[:, None, :].expand(-1, n, -1)
        qs1, qs2, _ = critic(s_rep, actions)
        # log E_p[exp(Q)/p] estimated from n draws: logsumexp(Q - log p) - log n.
        lse1 = torch.logsumexp(qs1.float() - log_density, 1) - math.log(n)
        lse2 = torch.logsumexp(qs2.float() - log_density, 1) - math.log(n)
        conservative = (lse1 - q1.float()).mean() + (lse2 - q2.float()).mean()
        fail = functional.binary_cross_entropy_with_logits(fail_logit.float(), batch["y"].float())
        total = bellman + c.alpha * conservative + c.lambda_fail * fail
        ensemble_fail = torch.zeros(())
        if critic.ensemble is not None:
            # Each member sees the batch through its own bootstrap weights (B, M).
            logits = critic.members(s, u).float()
            weight = batch["w"].T
            losses = functional.binary_cross_entropy_with_logits(
                logits, batch["y"].float().expand_as(logits), reduction="none"
            )
            ensemble_fail = ((weight * losses).sum(1) / weight.sum(1).clamp_min(1.0)).mean()
            total = total + c.lambda_fail * ensemble_fail
        value_loss = torch.zeros(())
        if critic.value is not None:
            with torch.no_grad():
                q_target = torch.minimum(*self.target(s, u)[:2]).float()
            d = q_target - critic.state_value(s).float()
            value_loss = ((c.awr_expectile - (d < 0).float()).abs() * d.pow(2)).mean()
            total = total + value_loss
        terms = CriticLosses(
            total=_item(total),
            bellman=_item(bellman),
            conservative=_item(conservative),
            fail=_item(fail),
            q_data=_item(torch.minimum(q1, q2).mean()),
            q_sampled=_item(torch.minimum(qs1, qs2).mean()),
            ensemble_fail=_item(ensemble_fail),
            value=_item(value_loss),
        )
        return total, terms

    def actor_loss(self, batch: dict[str, torch.Tensor]):
        """The actor objective and its terms (the critic is held fixed)."""
        c = self.config
        s, u = batch["s"], batch["u"]
        pi = self.model.actor(s)
        anchor = (pi.float() - u).pow(2).sum(-1)
        regulariser = pi.float().pow(2).sum(-1).mean()
        if c.actor_objective == "awr":
            with torch.no_grad():
                q = torch.minimum(*self.model.critic(s, u)[:2]).float()
                advantage = q - self.model.critic.state_value(s).float()
                w = torch.exp(advantage / c.awr_temperature).clamp(max=c.awr_max_weight)
            q_term = (w * anchor).sum() / w.sum()
            total = q_term + c.beta * regulariser
            terms = (total, q_term, anchor.mean(), regulariser)
            return total, ActorLosses(*(_item(x) for x in terms))
        q1, q2, _ = self.model.critic(s, pi)
        q = torch.minimum(q1, q2).float()
        scale = q.abs().mean().detach().clamp_min(1e-3)
        q_term = -(q / scale).mean()
        anchor = anchor.mean()
        total = q_term + c.lambda_anchor * anchor + c.beta * regulariser
        return total, ActorLosses(*(_item(x) for x in (total, q_term, anchor, regulariser)))

    def update(self, batch: dict[str, torch.Tensor], generator=None):
        """One critic update, then one actor update (Algorithm 1, steps 2 and 3)."""
        c = self.config
        device_type = batch["s"].device.type
        with torch.autocast(device_type, dtype=torch.bfloat16, enabled=c.bf16):
            critic_total, critic_terms = self.critic_loss(batch, generator)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_total.backward()
        self.critic_opt.step()

        self.model.critic.requires_grad_(False)
        with torch.autocast(device_type, dtype=torch.bfloat16, enabled=c.bf16):
            actor_total, actor_terms = self.actor_loss(batch)
        self.actor_opt.zero_grad(set_to_none=True)
        actor_total.backward()
        self.actor_opt.step()
        self.model.critic.requires_grad_(True)

        self.updates += 1
        if c.polyak > 0:
            with torch.no_grad():
                for tp, p in zip(
                    self.target.parameters(), self.model.critic.parameters(), strict=True
                ):
                    tp.lerp_(p, c.polyak)
        elif self.updates % c.target_period == 0:
            self.target.load_state_dict(self.model.critic.state_dict())
        return critic_terms, actor_terms
