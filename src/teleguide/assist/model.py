"""What the assistance needs from a learned model, as a structural type (NumPy only).

:class:`teleguide.learn.export.NumpyModel` is the model the real-time loop runs; any
object with these members works (an example's goal-seeking actor, a test's stub), so
the assistance never checks for attributes at run time.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np


class ScoreCalibration(Protocol):
    """Maps a raw critic score to ``Q~`` in [0, 1]; ``tau`` is the feasibility threshold."""

    @property
    def tau(self) -> float: ...

    def normalise(self, q: Any) -> Any: ...


class FailureWarning(Protocol):
    """A fitted failure warning (:class:`teleguide.learn.risk.Risk` is one): a risk per
    frame from ``Q~`` and the failure head's ``p^(H)``, its smoothing time constant and
    its alarm threshold, calibrated on training successes."""

    @property
    def failure(self) -> str: ...  # whose p^(H) it reads: "head" (or "ensemble")

    @property
    def smoothing_s(self) -> float: ...

    @property
    def threshold(self) -> float: ...

    def raw(self, q_norm: Any, p_fail: Any, disagreement: Any = None) -> Any: ...


class AssistModel(Protocol):
    """A critic and an actor on raw observations and actions, batch first; the model
    clips its inputs to its training range."""

    @property
    def obs_dim(self) -> int: ...

    @property
    def act_dim(self) -> int: ...

    @property
    def calibration(self) -> ScoreCalibration | None: ...

    @property
    def warning(self) -> FailureWarning | None:
        """The warning fitted with the model (None: the checkpoint has none)."""
        ...

    @property
    def observation_keys(self) -> tuple[str, ...]:
        """The dataset features its observation is made of, in order."""
        ...

    @property
    def directions(self) -> tuple[str, ...]:
        """What ``evaluate``'s ``direction`` may be: "actor", and "chunk" and "prior" for
        a model with the chunk direction."""
        ...

    def evaluate(
        self, s: np.ndarray, a: np.ndarray, failure: bool = True, direction: str = "actor"
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
        """``min(Q1, Q2)`` (B,), the failure probability (B,) or None unless ``failure``,
        and the direction's action (B, act_dim)."""
        ...
