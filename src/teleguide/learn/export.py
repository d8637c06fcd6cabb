"""The trained model for the real-time loop: plain NumPy weights and forward pass.

No torch import: the assistance path loads ``model.safetensors`` with safetensors'
NumPy reader and evaluates the same layers as :mod:`teleguide.learn.networks`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from safetensors import SafetensorError
from safetensors.numpy import load_file

from teleguide.errors import CheckpointError
from teleguide.learn.calibration import Calibration
from teleguide.learn.risk import RISK_FILE, Risk

# What a checkpoint that does not record its observation read (before it was recorded).
OLDER_OBSERVATION = ("observation.state", "observation.environment_state")


def _read_json(path: Path) -> dict:
    """A checkpoint's JSON file, or a :class:`CheckpointError` naming it."""
    try:
        value = json.loads(path.read_text())
    except FileNotFoundError:
        raise CheckpointError(f"{path}: file is missing") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise CheckpointError(f"{path}: not valid JSON ({error})") from None
    if not isinstance(value, dict):
        raise CheckpointError(f"{path}: expected a JSON object")
    return value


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


class NumpyModel:
    """Actor and critic of a checkpoint, batch-first NumPy (float32 weights)."""

    def __init__(
        self,
        weights: dict[str, np.ndarray],
        q_bound: float,
        calibration: Calibration,
        observation_keys: tuple[str, ...] = OLDER_OBSERVATION,
        warning: Risk | None = None,
    ):
        w = {k: np.asarray(v, dtype=np.float32) for k, v in weights.items()}
        self.calibration = calibration
        self.warning = warning  # the failure warning fitted with it (risk.json)
        self.observation_keys = tuple(observation_keys)
        self.q_bound = float(q_bound)
        obs_mean, obs_std = w["norm.obs_mean"], w["norm.obs_std"]
        obs_low, obs_high = w["norm.obs_low"], w["norm.obs_high"]
        act_low, act_high = w["norm.act_low"], w["norm.act_high"]
        self.obs_dim, self.act_dim = len(obs_mean), len(act_low)
        # Actor and both critic trunks run side by side, so that a batch-1 call is a few
        # NumPy calls deep: the three first layers as one matmul on [s, a], then the
        # hidden layers stacked (3, n, n), then the outputs.
        actor = _layers(w, "actor.net.")
        t1, t2 = _layers(w, "critic.trunk1."), _layers(w, "critic.trunk2.")
        # First layer on the joined input [s, a]: the actor's rows for a are zero.
        actor_first = np.concatenate(
            [actor[0][0], np.zeros((len(actor[0][0]), self.act_dim), np.float32)], axis=1
        )
        self._first = np.ascontiguousarray(np.concatenate([actor_first, t1[0][0], t2[0][0]]).T)
        self._first_b = np.concatenate([actor[0][1], t1[0][1], t2[0][1]])
        self._width = len(actor[0][1])
        self._hidden = [
            (
                np.ascontiguousarray(np.stack([a[0].T, b[0].T, c[0].T])),
                np.stack([a[1], b[1], c[1]])[:, None, :],
            )
            for a, b, c in zip(actor[1:-1], t1[1:], t2[1:], strict=True)
        ]
        self._actor_out = (np.ascontiguousarray(actor[-1][0].T), actor[-1][1])
        # Q1 on trunk 1, Q2 on trunk 2, the failure logit on trunk 1.
        q_heads = [w[f"critic.{h}.weight"][0] for h in ("head1", "head2")]
        self._q_heads = np.ascontiguousarray(np.stack(q_heads)[:, :, None])  # (2, hidden, 1)
        self._q_bias = np.array([[w[f"critic.{h}.bias"][0]] for h in ("head1", "head2")])
        self._fail = (w["critic.fail_head.weight"][0], w["critic.fail_head.bias"][0])
        self._act_mid = 0.5 * (act_high + act_low)
        self._act_half = 0.5 * (act_high - act_low)
        # [s, a] is clipped to the training box (in float64, so that huge inputs cannot
        # overflow), then standardised: s by the data's mean and std, a to [-1, 1].
        self._low64 = np.concatenate([obs_low, act_low]).astype(np.float64)
        self._high64 = np.concatenate([obs_high, act_high]).astype(np.float64)
        self._offset = np.concatenate([obs_mean, self._act_mid])
        self._scale = np.concatenate([1.0 / obs_std, 1.0 / self._act_half])

    @classmethod
    def load(cls, directory: Path | str) -> NumpyModel:
        """From a checkpoint directory written by :func:`teleguide.learn.checkpoint.save`."""
        directory = Path(directory)
        config = _read_json(directory / "config.json")
        calibration_path = directory / "calibration.json"
        data = _read_json(calibration_path)
        try:
            calibration = Calibration.from_dict(data)
        except CheckpointError as error:
            raise CheckpointError(f"{calibration_path}: {error}") from None
        weights_path = directory / "model.safetensors"
        try:
            weights = load_file(weights_path)
        except (SafetensorError, OSError) as error:
            raise CheckpointError(f"{weights_path}: unreadable safetensors ({error})") from None
        keys = config.get("dataset", {}).get("observation_keys", OLDER_OBSERVATION)
        warning = None
        risk_path = directory / RISK_FILE
        if risk_path.is_file():  # checkpoints from before the warning have none
            try:
                warning = Risk.from_dict(_read_json(risk_path))
            except CheckpointError as error:
                raise CheckpointError(f"{risk_path}: {error}") from None
        try:
            return cls(weights, float(config["q_bound"]), calibration, tuple(keys), warning)
        except (KeyError, IndexError, ValueError, TypeError) as error:
            raise CheckpointError(
                f"{weights_path}: not the tensors of a teleguide model ({error!r})"
            ) from None

    def _inputs(self, s: np.ndarray, a: np.ndarray) -> np.ndarray:
        """``[s, a]`` clipped to the training range, ``s`` standardised and ``a`` in
        box units (float32, batch first)."""
        x = np.concatenate([np.asarray(s, dtype=np.float64), np.asarray(a, dtype=np.float64)], 1)
        np.maximum(x, self._low64, out=x)
        np.minimum(x, self._high64, out=x)
        x = x.astype(np.float32)
        x -= self._offset
        x *= self._scale
        return x

    def evaluate(
        self, s: np.ndarray, a: np.ndarray, failure: bool = True
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
        """``min(Q1, Q2)``, the failure probability (None unless ``failure``) and the
        actor's action, for raw observations ``s`` and actions ``a`` (batch first)."""
        h = self._inputs(s, a) @ self._first  # (B, 3 hidden): actor, trunk 1, trunk 2
        h += self._first_b
        np.maximum(h, 0.0, out=h)
        width = self._width
        h = h.reshape(len(h), 3, width).transpose(1, 0, 2)  # (3, B, hidden)
        for w, b in self._hidden:
            h = np.matmul(h, w)
            h += b
            np.maximum(h, 0.0, out=h)
        pi = h[0] @ self._actor_out[0]
        pi += self._actor_out[1]
        np.tanh(pi, out=pi)
        pi *= self._act_half
        pi += self._act_mid
        q = np.matmul(h[1:], self._q_heads)[..., 0]  # (2, B): Q1 on trunk 1, Q2 on trunk 2
        q += self._q_bias
        q *= 1.0 / self.q_bound
        np.tanh(q, out=q)
        q = q.min(0) * self.q_bound
        p = None
        if failure:
            logit = h[1] @ self._fail[0] + self._fail[1]
            p = 1.0 / (1.0 + np.exp(-logit))
        return q, p, pi

    def score(self, s: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``min(Q1, Q2)`` and the failure probability for raw ``s`` and ``a``."""
        q, p, _ = self.evaluate(s, a)
        if p is None:  # evaluate computes it whenever failure=True, as here
            raise RuntimeError("evaluate(failure=True) returned no failure probability")
        return q, p

    def act(self, s: np.ndarray) -> np.ndarray:
        """The actor's action for raw ``s``, inside the action box."""
        return self.evaluate(s, np.zeros((len(s), self.act_dim), np.float32), failure=False)[2]
