"""The trained model for the real-time loop: plain NumPy weights and forward pass.

No torch import: the assistance path loads ``model.safetensors`` with safetensors'
NumPy reader and evaluates the same layers as :mod:`teleguide.learn.networks`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from safetensors.numpy import load_file

from teleguide.learn.calibration import Calibration


def _layers(weights: dict[str, np.ndarray], prefix: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """(W, b) of an ``nn.Sequential`` of Linear/ReLU stored under ``prefix``."""
    indices = sorted(
        {
            int(k[len(prefix) :].split(".")[0])
            for k in weights
            if k.startswith(prefix) and k.endswith(".weight")
        }
    )
    return [(weights[f"{prefix}{i}.weight"], weights[f"{prefix}{i}.bias"]) for i in indices]


def _mlp(x: np.ndarray, layers: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """Layers given as (W^T, b), ReLU between them."""
    for k, (w, b) in enumerate(layers):
        x = x @ w + b
        if k < len(layers) - 1:
            np.maximum(x, 0.0, out=x)
    return x


class NumpyModel:
    """Actor and critic of a checkpoint, batch-first NumPy (float32 weights)."""

    def __init__(self, weights: dict[str, np.ndarray], q_bound: float, calibration: Calibration):
        w = {k: np.asarray(v, dtype=np.float32) for k, v in weights.items()}
        self.calibration = calibration
        self.q_bound = float(q_bound)
        self.obs_mean, self.obs_std = w["norm.obs_mean"], w["norm.obs_std"]
        self.obs_low, self.obs_high = w["norm.obs_low"], w["norm.obs_high"]
        self.act_low, self.act_high = w["norm.act_low"], w["norm.act_high"]
        self.obs_dim, self.act_dim = len(self.obs_mean), len(self.act_low)
        # The two critic trunks run side by side: one matmul for both first layers, then
        # stacked (2, n, n) weights, so that batch-1 calls are a few NumPy calls deep.
        t1, t2 = _layers(w, "critic.trunk1."), _layers(w, "critic.trunk2.")
        self._first = (
            np.ascontiguousarray(np.concatenate([t1[0][0], t2[0][0]]).T),
            np.concatenate([t1[0][1], t2[0][1]]),
        )
        self._hidden = [
            (np.ascontiguousarray(np.stack([a[0].T, b[0].T])), np.stack([a[1], b[1]])[:, None, :])
            for a, b in zip(t1[1:], t2[1:], strict=True)
        ]
        heads = [w[f"critic.{h}.weight"][0] for h in ("head1", "head2", "fail_head")]
        self._heads = np.stack(heads)  # (3, hidden): Q1 on trunk 1, Q2 on 2, failure on 1
        self._head_bias = np.array(
            [w[f"critic.{h}.bias"][0] for h in ("head1", "head2", "fail_head")]
        )
        self.actor = [(np.ascontiguousarray(wt.T), b) for wt, b in _layers(w, "actor.net.")]

    @classmethod
    def load(cls, directory: Path | str) -> NumpyModel:
        """From a checkpoint directory written by :func:`teleguide.learn.checkpoint.save`."""
        directory = Path(directory)
        config = json.loads((directory / "config.json").read_text())
        calibration = Calibration.from_dict(
            json.loads((directory / "calibration.json").read_text())
        )
        return cls(load_file(directory / "model.safetensors"), config["q_bound"], calibration)

    def _obs(self, s: np.ndarray) -> np.ndarray:
        s = np.clip(np.asarray(s, dtype=np.float64), self.obs_low, self.obs_high)
        return (s.astype(np.float32) - self.obs_mean) / self.obs_std

    def _act(self, a: np.ndarray) -> np.ndarray:
        a = np.clip(np.asarray(a, dtype=np.float64), self.act_low, self.act_high)
        a = a.astype(np.float32)
        return 2.0 * (a - self.act_low) / (self.act_high - self.act_low) - 1.0

    def score(self, s: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``min(Q1, Q2)`` and the failure probability for raw ``s`` and ``a``."""
        x = np.concatenate([self._obs(s), self._act(a)], axis=-1)
        h = x @ self._first[0] + self._first[1]  # (B, 2 hidden)
        np.maximum(h, 0.0, out=h)
        h = h.reshape(len(x), 2, -1).transpose(1, 0, 2)  # (2, B, hidden)
        for w, b in self._hidden:
            h = np.matmul(h, w) + b
            np.maximum(h, 0.0, out=h)
        q1 = h[0] @ self._heads[0] + self._head_bias[0]
        q2 = h[1] @ self._heads[1] + self._head_bias[1]
        logit = h[0] @ self._heads[2] + self._head_bias[2]
        bound = self.q_bound
        q = np.minimum(np.tanh(q1 / bound), np.tanh(q2 / bound)) * bound
        return q, 1.0 / (1.0 + np.exp(-logit))

    def act(self, s: np.ndarray) -> np.ndarray:
        """The actor's action for raw ``s``, inside the action box."""
        u = np.tanh(_mlp(self._obs(s), self.actor))
        return self.act_low + 0.5 * (u + 1.0) * (self.act_high - self.act_low)
