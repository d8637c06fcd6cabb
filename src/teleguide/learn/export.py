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
    for k, (w, b) in enumerate(layers):
        x = x @ w.T + b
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
        self.trunk1, self.trunk2 = _layers(w, "critic.trunk1."), _layers(w, "critic.trunk2.")
        self.head1 = (w["critic.head1.weight"], w["critic.head1.bias"])
        self.head2 = (w["critic.head2.weight"], w["critic.head2.bias"])
        self.fail_head = (w["critic.fail_head.weight"], w["critic.fail_head.bias"])
        self.actor = _layers(w, "actor.net.")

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
        s = np.clip(np.asarray(s, dtype=np.float32), self.obs_low, self.obs_high)
        return (s - self.obs_mean) / self.obs_std

    def _act(self, a: np.ndarray) -> np.ndarray:
        a = np.asarray(a, dtype=np.float32)
        return 2.0 * (a - self.act_low) / (self.act_high - self.act_low) - 1.0

    def score(self, s: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``min(Q1, Q2)`` and the failure probability for raw ``s`` and ``a``."""
        x = np.concatenate([self._obs(s), self._act(a)], axis=-1)
        h1 = np.maximum(_mlp(x, self.trunk1), 0.0)
        h2 = np.maximum(_mlp(x, self.trunk2), 0.0)
        b = self.q_bound
        q1 = b * np.tanh((h1 @ self.head1[0].T + self.head1[1])[..., 0] / b)
        q2 = b * np.tanh((h2 @ self.head2[0].T + self.head2[1])[..., 0] / b)
        logit = (h1 @ self.fail_head[0].T + self.fail_head[1])[..., 0]
        return np.minimum(q1, q2), 1.0 / (1.0 + np.exp(-logit))

    def act(self, s: np.ndarray) -> np.ndarray:
        """The actor's action for raw ``s``, inside the action box."""
        u = np.tanh(_mlp(self._obs(s), self.actor))
        return self.act_low + 0.5 * (u + 1.0) * (self.act_high - self.act_low)
