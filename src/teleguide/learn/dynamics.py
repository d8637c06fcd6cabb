"""The look-ahead model: where the goal-frame positions will be a chunk of frames on.

The ``model`` direction (:mod:`teleguide.learn.lookahead`) scores candidate commands by
the goal value at the state they lead to. What a command does to a held part is mostly
known: the arms' kinematics and the grasp say where the part would go if it moved rigidly
with the tool (:meth:`teleguide.learn.value_gradient.ValueGradient.free_motion`, the
*rigid motion* ``delta``). What they do not say is what contact and slip change: a peg
pushed down on the rim of its hole stops there, a cup set down stays on the table. So
the model learns that part alone, from the episodes::

    x      = the goal-frame positions at frame t           (the goal value's inputs)
    delta  = their rigid motion over K frames at the mean command of frames t .. t+K-1
    target = x(t + K) - x(t) - delta                        (what contact and slip add)
    L_k    = MSE(f_k(x, delta), target / std(target)),   prediction = delta + mean_k f_k

on the goal value's frames (a part within its radius of its goal) whose chunk stays within
the episode. Each ``f_k`` is a small SiLU MLP; the members differ by initialisation and
batches, and their spread is the model's doubt, which the direction charges for (MOPO and
MOReL's pessimism). It is fitted after the checkpoint is written, with a random stream of
its own, and saved beside it as ``dynamics.safetensors``; :class:`teleguide.learn.export.
GoalDynamics` is its NumPy inference.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import save_file
from torch import nn

from teleguide.data.transitions import Transitions
from teleguide.errors import DatasetError
from teleguide.learn.export import DYNAMICS_FILE, DYNAMICS_META
from teleguide.learn.value_gradient import ValueGradient


def _network(width_in: int, hidden: int, width_out: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(width_in, hidden), nn.SiLU(), nn.Linear(hidden, hidden), nn.SiLU(),
        nn.Linear(hidden, width_out),
    )  # fmt: skip


def chunk_examples(
    geometry: ValueGradient, t: Transitions, frames: int, fps: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(x, delta, change)`` of every frame of ``t`` that the goal value covers and whose
    next ``frames`` frames lie in its episode: the goal value's inputs, their rigid motion
    at the chunk's mean command (``geometry``'s kinematics and grasp), and their change
    over the chunk."""
    goal = geometry.goal_value
    if goal is None:
        raise DatasetError("the look-ahead model reads the goal value's inputs; train it first")
    n = len(t)
    ahead = np.arange(n) + frames
    valid = ahead < n
    valid[valid] &= (t.episode_index[ahead[valid]] == t.episode_index[valid]) & (
        t.frame_index[ahead[valid]] == t.frame_index[valid] + frames
    )
    obs = t.observations.astype(np.float64)
    valid &= goal.covers(obs)
    rows = np.flatnonzero(valid)
    if len(rows) == 0:
        raise DatasetError(
            "the look-ahead model needs frames near a goal with a full chunk after them; "
            "the training episodes have none"
        )
    # The mean command over each chunk, by a running sum over the frames.
    actions = np.concatenate([np.zeros((1, t.actions.shape[1])), np.cumsum(t.actions, axis=0)])
    mean_command = (actions[rows + frames] - actions[rows]) / frames
    seconds = frames / fps
    x = obs[rows][:, goal.inputs]
    delta = np.stack(
        [geometry.free_motion(obs[r], u, seconds) for r, u in zip(rows, mean_command, strict=True)]
    )
    change = obs[rows + frames][:, goal.inputs] - x
    return x, delta, change


def train_dynamics(
    x: np.ndarray,
    delta: np.ndarray,
    change: np.ndarray,
    inputs: np.ndarray,
    out: Path,
    frames: int,
    seconds: float,
    steps: int,
    hidden: int = 64,
    members: int = 5,
    lr: float = 1e-3,
    batch_size: int = 512,
    seed: int = 0,
) -> list[float]:
    """Fit the look-ahead model's ``members`` networks on the examples of
    :func:`chunk_examples` and save it in ``out``; returns each member's last batch loss."""
    residual = change - delta
    x_mean, x_std = x.mean(0), np.maximum(x.std(0), 1e-6)
    d_std = np.maximum(np.sqrt(np.square(delta).mean(0)), 1e-6)  # RMS: delta is 0 at rest
    r_std = np.maximum(residual.std(0), 1e-6)
    z = np.concatenate([(x - x_mean) / x_std, delta / d_std], axis=1)
    z_t = torch.as_tensor(z, dtype=torch.float32)
    y_t = torch.as_tensor(residual / r_std, dtype=torch.float32)
    generator = torch.Generator().manual_seed(seed + 7)  # a stream of its own
    tensors = {
        name: torch.as_tensor(value, dtype=torch.float32)
        for name, value in (
            ("x_mean", x_mean),
            ("x_std", x_std),
            ("delta_std", d_std),
            ("residual_std", r_std),
        )
    }
    losses, trained = [], []
    for member in range(members):
        torch.manual_seed(seed + 7 + 1000 * member)
        net = _network(z.shape[1], hidden, y_t.shape[1])
        opt = torch.optim.Adam(net.parameters(), lr=lr)
        loss = torch.zeros(())
        for _ in range(steps):
            idx = torch.randint(len(z_t), (batch_size,), generator=generator)
            loss = torch.mean(torch.square(net(z_t[idx]) - y_t[idx]))
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
        losses.append(float(loss.item()))
        trained.append(net)
        tensors |= {
            f"net{member}.{k}": v.detach().contiguous() for k, v in net.state_dict().items()
        }
    save_file(tensors, str(Path(out) / DYNAMICS_FILE))
    # How much of the change over a chunk the rigid motion alone explains, and how much the
    # fitted model does, on these training examples: the share of its variance left.
    with torch.no_grad():
        fitted = torch.stack([net(z_t) for net in trained]).mean(0).numpy() * r_std
    total = float(np.square(change - change.mean(0)).sum())
    meta = {
        "inputs": [int(i) for i in inputs],
        "frames": int(frames),
        "seconds": float(seconds),
        "members": members,
        "hidden": hidden,
        "steps": steps,
        "examples": len(x),
        "losses": losses,
        "unexplained_at_rest": float(np.square(change).sum()) / max(total, 1e-12),
        "unexplained_rigid": float(np.square(change - delta).sum()) / max(total, 1e-12),
        "unexplained_fitted": float(np.square(change - delta - fitted).sum()) / max(total, 1e-12),
    }
    (Path(out) / DYNAMICS_META).write_text(json.dumps(meta, indent=2) + "\n")
    return losses
