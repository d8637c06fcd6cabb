"""The chunk direction: a success critic over action chunks, and the behaviour prior
whose draws it re-ranks (re-ranking in the style of V-GPS, Nakamoto et al. 2024, and
IDQL, Hansen-Estruch et al. 2023).

A 40 ms command barely changes where a part goes, and a SARSA critic of smooth human
commands ranks one against another by about 1% of its spread (docs/results/assistance.md). What
is ranked here is a manoeuvre, the mean command over the next ``K`` frames, scored by
how the episode it was part of ended (a Monte Carlo target, undiscounted: every frame of a
success is rewarded alike, so a discount would only say how near the episode's end is)::

    u_bar_t = mean_{k < K'} u_{t+k},  K' = min(K, n - t)           (box units)
    z_t     = 1 if the episode succeeded else 0
    L_Q     = sum_j BCE(sigmoid(l_j(s, u_bar)), z)                   (two success logits)
    L_prior = -log N(u_bar; mu(s), diag sigma(s)^2)

The critic has no conservative term: it is only asked about the operator's command and
the prior's draws, which stay where the data is (the prior is the support constraint).
At run time the direction is ``argmax_c min_j l_j(s, c)`` over the operator's command,
the prior's mean and its fixed draws (:class:`teleguide.learn.networks.ChunkDirection`).
It trains after the critic and actor, on their training episodes, with its own random
stream, so that they are the same with it or without it.
"""

from __future__ import annotations

import csv
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional

from teleguide.data.transitions import Transitions
from teleguide.learn.config import LearnConfig
from teleguide.learn.networks import ChunkDirection, Normalizer


def chunk_actions(t: Transitions, frames: int) -> np.ndarray:
    """Each row's chunk action: the mean raw action over its next ``frames`` frames, cut
    at the episode's end (rows are episodes in frame order, as built)."""
    actions = np.empty_like(t.actions)
    starts = np.flatnonzero(np.r_[True, np.diff(t.episode_index) != 0])
    for start, stop in zip(starts, np.r_[starts[1:], len(t)], strict=True):
        a = t.actions[start:stop].astype(np.float64)
        cumulative = np.concatenate([np.zeros((1, a.shape[1])), np.cumsum(a, 0)])
        first = np.arange(stop - start)
        last = np.minimum(first + frames, stop - start)
        actions[start:stop] = (cumulative[last] - cumulative[first]) / (last - first)[:, None]
    return actions


@dataclass(frozen=True)
class ChunkLosses:
    """One chunk update's terms (floats, for the log)."""

    critic: float  # the two heads' BCE against the outcome
    prior: float  # the prior's negative log-likelihood per action dimension
    prior_std: float  # its mean sigma, box units
    success_data: float  # mean predicted success of the data's chunks


class ChunkLearner:
    """Updates of a :class:`ChunkDirection` on normalised batches ``s``, ``u_bar`` and
    ``z`` (the outcome)."""

    def __init__(self, chunk: ChunkDirection, config: LearnConfig) -> None:
        self.chunk, self.config = chunk, config
        self.critic_opt = torch.optim.Adam(chunk.critic.parameters(), lr=config.chunk_lr)
        self.prior_opt = torch.optim.Adam(chunk.prior.parameters(), lr=config.chunk_lr)

    def update(self, batch: dict[str, torch.Tensor]) -> ChunkLosses:
        s, u, z = batch["s"], batch["u_bar"], batch["z"]
        l1, l2 = self.chunk.critic(s, u)
        bce = functional.binary_cross_entropy_with_logits
        critic = bce(l1, z) + bce(l2, z)
        self.critic_opt.zero_grad(set_to_none=True)
        critic.backward()
        self.critic_opt.step()

        mean, log_std = self.chunk.prior(s)
        z = (u - mean) / log_std.exp()
        nll = (0.5 * z.pow(2) + log_std + 0.5 * math.log(2 * math.pi)).mean()
        self.prior_opt.zero_grad(set_to_none=True)
        nll.backward()
        self.prior_opt.step()
        return ChunkLosses(
            critic=critic.item(),
            prior=nll.item(),
            prior_std=log_std.exp().mean().item(),
            success_data=torch.sigmoid(torch.minimum(l1, l2)).mean().item(),
        )


def train_chunk(
    chunk: ChunkDirection, norm: Normalizer, t: Transitions, config: LearnConfig, out: Path
) -> None:
    """Fit the chunk direction on ``t`` (the critic's training episodes); the losses go
    to ``OUT/chunk_losses.csv``. Seeded with ``config.seed`` on a stream of its own."""
    device = config.device
    u_bar = chunk_actions(t, config.chunk_frames)
    with torch.no_grad():
        data = {
            "s": norm.obs(torch.as_tensor(t.observations, device=device)),
            "u_bar": norm.act(torch.as_tensor(u_bar, device=device)),
            "z": torch.as_tensor((t.rewards > 0).astype(np.float32), device=device),
        }
    learner = ChunkLearner(chunk, config)
    generator = torch.Generator(device=device).manual_seed(config.seed + 4)
    columns = ["step", *ChunkLosses.__dataclass_fields__]
    rows = []
    for step in range(1, config.chunk_steps + 1):
        idx = torch.randint(len(t), (config.batch_size,), generator=generator, device=device)
        terms = learner.update({k: v[idx] for k, v in data.items()})
        if step % config.log_every == 0 or step == config.chunk_steps:
            rows.append([step, *asdict(terms).values()])
    with open(Path(out) / "chunk_losses.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(columns)
        writer.writerows(rows)
