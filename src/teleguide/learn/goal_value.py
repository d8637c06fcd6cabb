"""The goal value: how likely the episode is to succeed, read from where each part is
relative to its goal alone.

The critic reads the whole observation, and from 320 episodes whose goals barely move it
learns where parts *usually* succeed as much as where they succeed relative to the goal:
its gradient along a tool's motion agrees with the goal-knowing oracle only in part. This
value is a function of the goal-frame positions only (``<part>@<goal>.x/y/z``,
:mod:`teleguide.data.goal_frames`), so a displacement of a part or of its goal moves it by
the offset alone, wherever the goal is::

    z   = 1 if the episode succeeded else 0          (every frame of an episode alike)
    L_k = BCE(sigmoid(f_k(x)), z),  x = the goal-frame positions, standardised
    V   = mean_k sigmoid(f_k(x))

on the frames where a part is within a radius of its goal (15 cm: the approach, where the
offset is what decides; a peg still on the table says nothing about it). Each ``f_k`` is a
small MLP with smooth (SiLU) units, so that its gradient is defined everywhere (a ReLU
network's is piecewise constant, and its finite differences are steps); the members differ
by their initialisation and batches, and their mean has a steadier slope than any one.
It trains after the critic and actor, on their training episodes, with a random stream of
its own, and is saved beside the checkpoint as ``goal_value.safetensors`` with its inputs' indices
in the observation. :class:`teleguide.learn.export.GoalValue` is its NumPy inference.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import save_file
from torch import nn
from torch.nn import functional

from teleguide.data.schema import ENVIRONMENT, observation_size
from teleguide.data.transitions import Transitions
from teleguide.errors import DatasetError
from teleguide.learn.export import GOAL_VALUE_FILE, GOAL_VALUE_META, near_goal


def goal_inputs(keys: Sequence[str], environment_names: Sequence[str]) -> list[int]:
    """Indices in the observation made of ``keys`` of every goal-frame position entry
    (none when the observation has no object features, or they have no goal frames)."""
    if ENVIRONMENT not in keys:
        return []
    start = observation_size(list(keys)[: list(keys).index(ENVIRONMENT)], len(environment_names))
    return [
        start + i
        for i, name in enumerate(environment_names)
        if "@" in name and name.rsplit(".", 1)[1] in ("x", "y", "z")
    ]


def _network(width_in: int, hidden: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(width_in, hidden), nn.SiLU(), nn.Linear(hidden, hidden), nn.SiLU(),
        nn.Linear(hidden, 1),
    )  # fmt: skip


def train_goal_value(
    t: Transitions,
    inputs: Sequence[int],
    out: Path,
    steps: int,
    hidden: int = 64,
    members: int = 5,
    radius: float = 0.15,
    lr: float = 1e-3,
    batch_size: int = 512,
    seed: int = 0,
) -> list[float]:
    """Fit the goal value's ``members`` networks on the frames of ``t`` (the critic's
    training episodes) whose part is within ``radius`` of its goal, and save them in
    ``out``; returns each member's last batch loss."""
    x_all = t.observations[:, list(inputs)].astype(np.float64)
    keep = near_goal(x_all, radius)
    if not keep.any():
        raise DatasetError(
            f"the goal value needs frames with a part within {radius} m of its goal; the "
            "training episodes have none (set --goal-value-radius, or --goal-value-steps 0)"
        )
    x = torch.as_tensor(x_all[keep], dtype=torch.float32)
    z = torch.as_tensor((t.rewards[keep] > 0).astype(np.float32))
    mean, std = x.mean(0), x.std(0).clamp_min(1e-6)
    x = (x - mean) / std
    generator = torch.Generator().manual_seed(seed + 5)  # a stream of its own
    tensors = {"mean": mean, "std": std}
    losses = []
    for member in range(members):
        torch.manual_seed(seed + 5 + 1000 * member)
        net = _network(len(inputs), hidden)
        opt = torch.optim.Adam(net.parameters(), lr=lr)
        loss = torch.zeros(())
        for _ in range(steps):
            idx = torch.randint(len(x), (batch_size,), generator=generator)
            loss = functional.binary_cross_entropy_with_logits(net(x[idx])[:, 0], z[idx])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
        losses.append(float(loss.item()))
        tensors |= {
            f"net{member}.{k}": v.detach().contiguous() for k, v in net.state_dict().items()
        }
    save_file(tensors, str(Path(out) / GOAL_VALUE_FILE))
    meta = {
        "inputs": [int(i) for i in inputs],
        "members": members,
        "hidden": hidden,
        "steps": steps,
        "radius_m": radius,
        "frames": int(keep.sum()),
        "losses": losses,
    }
    (Path(out) / GOAL_VALUE_META).write_text(json.dumps(meta, indent=2) + "\n")
    return losses
