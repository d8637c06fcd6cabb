"""The takeover model: what the expert who takes the leaders over commands, where.

In a collection with a watching expert (``teleguide collect --intervene expert``,
:mod:`teleguide.sim.intervention`) the frames where the expert held the leaders show a
different command at the novice's own states: the one thing that plain teleoperation
never shows. This fits that command, in the terms the value gradient already uses: how
fast it moves the parts relative to their goals (the goal value's inputs, the goal-frame
positions), read through the arms' kinematics and the grasp from the frame's joint
command (:meth:`teleguide.learn.value_gradient.ValueGradient.free_motion` over one
second)::

    x = the goal-frame positions at frame t               (the goal value's inputs)
    v = their rigid velocity under the frame's command     (m/s)
    L_k = sum_t w_t ||f_k(x_t) - v_t / std(v)||^2 / sum_t w_t,   prediction = mean_k f_k

on the goal value's frames (a part within its radius of its goal): the expert's networks
on every frame with the takeover frames weighing together as much as all the others
(``"iwr"``, Intervention Weighted Regression: Mandlekar et al. 2020; where the expert took
over its command wins, and the operators' frames around fill the field in), or on the
takeover frames alone (``"hg_dagger"``, Kelly et al. 2019); and beside them the operators'
networks, the same fit on the frames where the operator acted. One frame's command is a
poor sample of what anyone means to do there (tremor and pace move a peg's tip 16-60 mm/s
across near the hole, mostly not toward it), but the fitted mean is smooth: the
direction (:mod:`teleguide.learn.takeover`) reads the expert's fit, not one frame. The
critic trains on every frame, as before. It is
fitted after the checkpoint is written, on the platform's geometry
(:func:`teleguide.sim.lookahead.fit_takeover`), with a random stream of its own, and saved
beside it as ``takeover.safetensors``; :class:`teleguide.learn.export.TakeoverMotion` is
its NumPy inference.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import save_file
from torch import nn

from teleguide.data.reader import Dataset
from teleguide.data.schema import INTERVENTION
from teleguide.data.transitions import Transitions
from teleguide.errors import DatasetError
from teleguide.learn.config import LearnConfig
from teleguide.learn.export import TAKEOVER_FILE, TAKEOVER_META
from teleguide.learn.value_gradient import ValueGradient


def intervened(dataset: Dataset, t: Transitions) -> np.ndarray:
    """Per row of ``t``: whether the watching expert held the leaders at that frame."""
    if INTERVENTION not in dataset.features:
        raise DatasetError(
            f"{dataset.root}: no {INTERVENTION!r} feature; collect with --intervene expert"
        )
    out = np.zeros(len(t), dtype=bool)
    for index in np.unique(t.episode_index):
        rows = np.flatnonzero(t.episode_index == index)
        column = np.asarray(dataset.episode(int(index))[INTERVENTION], dtype=bool).reshape(-1)
        out[rows] = column[t.frame_index[rows]]
    return out


def takeover_examples(
    geometry: ValueGradient, t: Transitions, taken: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(x, v, taken)`` of every frame of ``t`` that the goal value covers: the goal
    value's inputs, their rigid velocity under the frame's command (m/s), and whether the
    expert held the leaders (``taken``, per row of ``t``)."""
    goal = geometry.goal_value
    if goal is None:
        raise DatasetError("the takeover model reads the goal value's inputs; train it first")
    obs = t.observations.astype(np.float64)
    rows = np.flatnonzero(goal.covers(obs))
    if not taken[rows].any():
        raise DatasetError(
            "the takeover model needs frames near a goal where the expert held the leaders; "
            "the training episodes have none"
        )
    actions = t.actions.astype(np.float64)
    x = obs[rows][:, goal.inputs]
    v = np.stack([geometry.free_motion(obs[r], actions[r], 1.0) for r in rows])
    return x, v, taken[rows]


def iwr_weights(taken: np.ndarray, weighting: str) -> np.ndarray:
    """Per example: ``"iwr"`` gives the takeover frames together the weight of all the
    others (at least 1 each); ``"hg_dagger"`` keeps the takeover frames alone."""
    taken = np.asarray(taken, dtype=bool)
    if weighting == "hg_dagger":
        return taken.astype(np.float64)
    ratio = max(1.0, float((~taken).sum()) / max(int(taken.sum()), 1))
    return np.where(taken, ratio, 1.0)


def _network(width: int, hidden: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(width, hidden), nn.SiLU(), nn.Linear(hidden, hidden), nn.SiLU(),
        nn.Linear(hidden, width),
    )  # fmt: skip


def train_takeover(
    x: np.ndarray,
    v: np.ndarray,
    taken: np.ndarray,
    inputs: np.ndarray,
    out: Path,
    config: LearnConfig,
) -> dict:
    """Fit the takeover model on the examples of :func:`takeover_examples` with
    ``config``'s ``takeover_*`` settings (the goal value's width and members), the
    expert's networks and the operators', and save it in ``out``; returns what
    ``takeover.json`` records."""
    expert = iwr_weights(taken, config.takeover_weighting)
    operators = (~np.asarray(taken, dtype=bool)).astype(np.float64)
    if not operators.any():
        raise DatasetError("the takeover model needs frames near a goal where the operator acted")
    keep = expert > 0
    x_mean = x[keep].mean(0)
    x_std = np.full(x.shape[1], config.near_value_scale)  # centimetres, as the near value
    # RMS over every example (0 at rest), so that both fits see targets of order 1.
    v_std = np.maximum(np.sqrt(np.square(v).mean(0)), 1e-6)
    z = torch.as_tensor((x - x_mean) / x_std, dtype=torch.float32)
    y = torch.as_tensor(v / v_std, dtype=torch.float32)
    generator = torch.Generator().manual_seed(config.seed + 11)  # a stream of its own
    tensors = {
        "x_mean": torch.as_tensor(x_mean, dtype=torch.float32),
        "x_std": torch.as_tensor(x_std, dtype=torch.float32),
        "velocity_std": torch.as_tensor(v_std, dtype=torch.float32),
    }
    losses: dict[str, list[float]] = {}
    for prefix, weights in (("net", expert), ("operators", operators)):
        # Batches drawn in proportion to the weights: the weighted loss, at a steadier noise.
        draw = torch.as_tensor(weights / weights.sum(), dtype=torch.float32)
        losses[prefix] = []
        for member in range(config.goal_value_members):
            torch.manual_seed(config.seed + 11 + 1000 * member + (prefix != "net"))
            net = _network(x.shape[1], config.goal_value_hidden)
            opt = torch.optim.Adam(net.parameters(), lr=1e-3)
            loss = torch.zeros(())
            for _ in range(config.takeover_steps):
                idx = torch.multinomial(
                    draw, config.batch_size, replacement=True, generator=generator
                )
                loss = torch.mean(torch.square(net(z[idx]) - y[idx]))
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
            losses[prefix].append(float(loss.item()))
            tensors |= {
                f"{prefix}{member}.{k}": t.detach().contiguous()
                for k, t in net.state_dict().items()
            }
    save_file(tensors, str(Path(out) / TAKEOVER_FILE))
    meta = {
        "inputs": [int(i) for i in inputs],
        "weighting": config.takeover_weighting,
        "members": config.goal_value_members,
        "hidden": config.goal_value_hidden,
        "steps": config.takeover_steps,
        "examples": len(x),
        "takeover_examples": int(np.asarray(taken).sum()),
        "losses": losses["net"],
        "operator_losses": losses["operators"],
    }
    (Path(out) / TAKEOVER_META).write_text(json.dumps(meta, indent=2) + "\n")
    return meta
