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

The *near-term* goal value is the same networks fitted on the same frames to another
label, that no failure follows within ``H`` frames (``1 - y^(H)``, at
``LearnConfig.near_value_horizon``), its inputs in centimetres rather than standardised:
where a peg is about to jam, what happens in the next seconds hangs on millimetres of
offset, which the episode's outcome (an operator may still retry) blurs. What a move
across would gain by it says where a part should be held back
(``GuidanceConfig.hold_back_value`` "near"); it is saved as ``near_value.safetensors``.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import save_file
from torch import nn
from torch.nn import functional

from teleguide.data.labels import failure_within
from teleguide.data.reader import Dataset, load_dataset
from teleguide.data.schema import ENVIRONMENT, observation_size
from teleguide.data.transitions import Transitions, build_transitions
from teleguide.errors import DatasetError
from teleguide.learn.config import LearnConfig
from teleguide.learn.export import (
    GOAL_VALUE_FILE,
    GOAL_VALUE_META,
    NEAR_VALUE_FILE,
    NEAR_VALUE_META,
    near_goal,
)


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
    fit = _Fit(steps, hidden, members, radius, None, lr, batch_size, seed + 5)
    return fit.save(t, t.rewards > 0, inputs, out, GOAL_VALUE_FILE, GOAL_VALUE_META, {})


def train_near_value(
    dataset: Dataset,
    t: Transitions,
    inputs: Sequence[int],
    out: Path,
    config: LearnConfig,
) -> list[float]:
    """Fit the near-term goal value on the same frames as the goal value (``t``, built
    from ``dataset``, whose labels give the failures): the probability that no failure
    follows within ``config.near_value_horizon`` frames, with inputs in units of
    ``config.near_value_scale``; save it in ``out`` and return each member's last loss."""
    no_failure_soon = no_failure_within(dataset, t, config.near_value_horizon)
    fit = _Fit(
        config.near_value_steps,
        config.goal_value_hidden,
        config.goal_value_members,
        config.goal_value_radius,
        config.near_value_scale,
        1e-3,
        config.batch_size,
        config.seed + 7,
    )
    extra = {"horizon_frames": config.near_value_horizon, "scale_m": config.near_value_scale}
    return fit.save(t, no_failure_soon, inputs, out, NEAR_VALUE_FILE, NEAR_VALUE_META, extra)


def no_failure_within(dataset: Dataset, t: Transitions, horizon: int) -> np.ndarray:
    """Per row of ``t``: whether no failure of its episode follows within ``horizon``
    frames (``1 - y^(H)`` at that horizon, from the dataset's labels)."""
    out = np.ones(len(t), dtype=bool)
    for index in np.unique(t.episode_index):
        rows = np.flatnonzero(t.episode_index == index)
        frames = t.frame_index[rows]
        n = int(frames.max()) + 1
        y = failure_within(n, dataset.labels[int(index)].failure_at(n), horizon)
        out[rows] = y[frames] == 0
    return out


@dataclass(frozen=True)
class _Fit:
    """How a goal-frame value is fitted: ``members`` networks of ``hidden`` units,
    ``steps`` updates each on the frames within ``radius`` (m) of a goal, inputs
    standardised (``scale`` None) or in units of ``scale`` metres (offsets of a few
    millimetres decide at contact, and a standardised input, its spread centimetres,
    leaves the networks too coarse there: on peg a goal value so fitted peaked 8 mm
    off the hole)."""

    steps: int
    hidden: int
    members: int
    radius: float
    scale: float | None
    lr: float
    batch_size: int
    stream: int  # the seed of its random stream

    def save(
        self,
        t: Transitions,
        good: np.ndarray,
        inputs: Sequence[int],
        out: Path,
        weights_file: str,
        meta_file: str,
        extra: dict,
    ) -> list[float]:
        x_all = t.observations[:, list(inputs)].astype(np.float64)
        keep = near_goal(x_all, self.radius)
        if not keep.any():
            raise DatasetError(
                f"the goal value needs frames with a part within {self.radius} m of its goal; "
                "the training episodes have none (set --goal-value-radius, or "
                "--goal-value-steps 0 --near-value-steps 0)"
            )
        x = torch.as_tensor(x_all[keep], dtype=torch.float32)
        z = torch.as_tensor(np.asarray(good)[keep].astype(np.float32))
        if self.scale is None:
            mean, std = x.mean(0), x.std(0).clamp_min(1e-6)
        else:
            mean, std = torch.zeros(x.shape[1]), torch.full((x.shape[1],), float(self.scale))
        x = (x - mean) / std
        generator = torch.Generator().manual_seed(self.stream)  # a stream of its own
        tensors = {"mean": mean, "std": std}
        losses = []
        for member in range(self.members):
            torch.manual_seed(self.stream + 1000 * member)
            net = _network(len(inputs), self.hidden)
            opt = torch.optim.Adam(net.parameters(), lr=self.lr)
            loss = torch.zeros(())
            for _ in range(self.steps):
                idx = torch.randint(len(x), (self.batch_size,), generator=generator)
                loss = functional.binary_cross_entropy_with_logits(net(x[idx])[:, 0], z[idx])
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
            losses.append(float(loss.item()))
            tensors |= {
                f"net{member}.{k}": v.detach().contiguous() for k, v in net.state_dict().items()
            }
        save_file(tensors, str(Path(out) / weights_file))
        meta = {
            "inputs": [int(i) for i in inputs],
            "members": self.members,
            "hidden": self.hidden,
            "steps": self.steps,
            "radius_m": self.radius,
            "frames": int(keep.sum()),
            "losses": losses,
            **extra,
        }
        (Path(out) / meta_file).write_text(json.dumps(meta, indent=2) + "\n")
        return losses


def fit_near_value(model_dir: Path | str, config: LearnConfig | None = None) -> list[float]:
    """Fit the near-term goal value beside an existing checkpoint, on its own training
    episodes, as ``teleguide train`` would have (``config``: the checkpoint's own settings
    for its width and batches, with ``near_value_*`` from ``config`` where given)."""
    directory = Path(model_dir)
    saved = json.loads((directory / "config.json").read_text())
    known = {f.name for f in fields(LearnConfig)}
    own = LearnConfig(**{k: v for k, v in saved["learn"].items() if k in known})
    if config is not None:
        own = replace(own, **{k: getattr(config, k) for k in known if k.startswith("near_value")})
    info = saved["dataset"]
    dataset = load_dataset(info["root"], labels=info.get("labels"))
    keys = tuple(own.observation_keys)
    t = build_transitions(dataset, own.horizon, keys, own.action_key, info["train_episodes"])
    environment = dataset.features.get(ENVIRONMENT, {}).get("names") or []
    inputs = goal_inputs(keys, environment)
    if not inputs:
        raise DatasetError(f"{dataset.root}: its object features have no goal frames")
    return train_near_value(dataset, t, inputs, directory, own)
