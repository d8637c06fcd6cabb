"""The failure warning: a risk per frame, smoothed, with a threshold set for a target
false-alarm rate. NumPy only, so that the real-time loop can run it.

Choices (``LearnConfig.risk``), each from the critic's outputs at the operator's command:

- ``q``: ``1 - Q~``, the paper's (how unlikely success looks);
- ``aux``: the failure probability ``p^(H)`` (failure within the next ``H`` frames);
- ``combined``: ``sigmoid(b + w_q (1 - Q~) + w_p logit p^(H))``, a two-input logistic
  calibration fitted on the calibration episodes' ``y^(H)``;
- ``either``: ``max(w_q (1 - Q~), w_p p^(H))``, with each input scaled by its own alarm
  threshold on the calibration episodes (each reads 1 where it alone would warn): a
  warning when either signal would give one. Unlike ``combined`` it fits no weight on the
  calibration frames, so it cannot learn a sign from a handful of failures; it keeps
  ``1 - Q~``'s early rise where the head warns late, and the head's where ``Q~`` does.

``p^(H)`` is the failure head's (``failure="head"``) or the mean of the failure
ensemble's members (``failure="ensemble"``, when the model has one).

With ``uncertainty_ref`` set, a frame whose disagreement exceeds what the calibration
episodes showed reads as riskier: ``1 - (1 - risk)(1 - e)``, where the excess ``e`` rises
from 0 at their 99th percentile to 1 at twice it. The disagreement is the spread of the
ensemble members' logits when the model has an ensemble, else ``|Q1 - Q2|``.
The risk is then low-passed (a first-order filter of time constant ``smoothing_s``), so
that one noisy frame cannot start a warning.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Literal

import numpy as np

from teleguide.errors import CheckpointError

RiskName = Literal["q", "aux", "combined", "either"]
RISK_NAMES = ("q", "aux", "combined", "either")
RISK_FILE = "risk.json"  # the fitted warning in a checkpoint, for the assistance
UNCERTAINTY_QUANTILE = 0.99  # of |Q1 - Q2| on training frames: where "far from data" starts


def _logit(p: np.ndarray) -> np.ndarray:
    p = np.clip(np.asarray(p, np.float64), 1e-4, 1.0 - 1e-4)
    return np.log(p / (1.0 - p))


@dataclass(frozen=True)
class Risk:
    """A fitted risk: its name, the combination's weights, its uncertainty reference, the
    smoothing and the alarm threshold."""

    name: str
    # b, w_q, w_p: the combination's (combined), or the inputs' scales (either, b unused).
    weights: tuple[float, float, float] = (0.0, 1.0, 0.0)
    # 99th percentile of the disagreement on the calibration episodes: the members' logit
    # standard deviation (ensemble), else |Q1 - Q2| / (Q_max - Q_min).
    uncertainty_ref: float | None = None
    failure: Literal["head", "ensemble"] = "head"  # whose p^(H) aux and combined read
    disagreement: Literal["q_trunks", "ensemble"] = "q_trunks"
    smoothing_s: float = 0.2
    threshold: float = 0.5

    def raw(
        self, q_norm: np.ndarray, p_fail: np.ndarray, disagreement: np.ndarray | None = None
    ) -> np.ndarray:
        """The unsmoothed risk of frames with normalised score ``q_norm``, failure
        probability ``p_fail`` and normalised trunk disagreement ``disagreement``."""
        q_norm = np.asarray(q_norm, np.float64)
        if self.name == "q":
            risk = 1.0 - q_norm
        elif self.name == "aux":
            risk = np.asarray(p_fail, np.float64)
        elif self.name == "either":
            _, w_q, w_p = self.weights
            risk = np.maximum(w_q * (1.0 - q_norm), w_p * np.asarray(p_fail, np.float64))
        else:
            b, w_q, w_p = self.weights
            risk = 1.0 / (1.0 + np.exp(-(b + w_q * (1.0 - q_norm) + w_p * _logit(p_fail))))
        if self.uncertainty_ref is not None and disagreement is not None:
            ref = max(self.uncertainty_ref, 1e-9)
            excess = np.clip(np.asarray(disagreement, np.float64) / ref - 1.0, 0.0, 1.0)
            risk = 1.0 - (1.0 - risk) * (1.0 - excess)
        return risk

    def smooth(self, raw: np.ndarray, fps: float) -> np.ndarray:
        """The first-order low-pass of one episode's raw risk, started at its first value."""
        raw = np.asarray(raw, np.float64)
        out = np.empty_like(raw)
        if not raw.size:
            return out
        alpha = 1.0 if self.smoothing_s <= 0 else 1.0 - math.exp(-1.0 / (fps * self.smoothing_s))
        level = raw[0]
        for i, value in enumerate(raw):
            level += alpha * (value - level)
            out[i] = level
        return out

    def to_dict(self) -> dict:
        """JSON-ready."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> Risk:
        """From :meth:`to_dict`, checked."""
        try:
            weights = tuple(float(w) for w in data["weights"])
            ref = data.get("uncertainty_ref")
            failure = data.get("failure", "head")  # risk files before the ensemble: head
            disagreement = data.get("disagreement", "q_trunks")
            risk = cls(
                name=str(data["name"]),
                weights=(weights[0], weights[1], weights[2]),
                uncertainty_ref=None if ref is None else float(ref),
                failure=failure,
                disagreement=disagreement,
                smoothing_s=float(data["smoothing_s"]),
                threshold=float(data["threshold"]),
            )
        except (KeyError, TypeError, ValueError, IndexError) as error:
            raise CheckpointError(
                f"risk needs name, weights, smoothing_s, threshold ({error})"
            ) from None
        if risk.name not in RISK_NAMES:
            raise CheckpointError(
                f"unknown risk {risk.name!r}; expected one of {', '.join(RISK_NAMES)}"
            )
        if risk.failure not in ("head", "ensemble"):
            raise CheckpointError(f"unknown failure {risk.failure!r}; expected head or ensemble")
        if risk.disagreement not in ("q_trunks", "ensemble"):
            raise CheckpointError(
                f"unknown disagreement {risk.disagreement!r}; expected q_trunks or ensemble"
            )
        return risk


def fit_combination(
    q_norm: np.ndarray, p_fail: np.ndarray, failure_soon: np.ndarray, l2: float = 1e-3
) -> tuple[float, float, float]:
    """``b, w_q, w_p`` of the logistic regression of ``y^(H)`` on ``1 - Q~`` and
    ``logit p^(H)``, by Newton's method (two inputs: it converges in a few steps)."""
    x = np.stack([1.0 - np.asarray(q_norm, np.float64), _logit(p_fail)], axis=1)
    mean, std = x.mean(0), x.std(0) + 1e-9
    z = np.concatenate([np.ones((len(x), 1)), (x - mean) / std], axis=1)
    y = np.asarray(failure_soon, np.float64)
    w = np.zeros(3)
    for _ in range(50):
        prob = 1.0 / (1.0 + np.exp(-(z @ w)))
        gradient = z.T @ (prob - y) / len(y) + l2 * np.r_[0.0, w[1:]]
        hessian = (z * (prob * (1 - prob))[:, None]).T @ z / len(y) + l2 * np.diag([0, 1, 1])
        step = np.linalg.solve(hessian + 1e-9 * np.eye(3), gradient)
        w -= step
        if np.abs(step).max() < 1e-8:
            break
    w_q, w_p = w[1] / std[0], w[2] / std[1]  # back to the inputs' own units
    return float(w[0] - w_q * mean[0] - w_p * mean[1]), float(w_q), float(w_p)
