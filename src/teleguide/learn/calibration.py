"""Score calibration: ``Q~ = clip((Q - Q_min) / (Q_max - Q_min), 0, 1)`` and ``tau``."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from teleguide.errors import CheckpointError


@dataclass(frozen=True)
class Calibration:
    """``Q_min``, ``Q_max`` from the training scores; ``tau`` from the successes'."""

    q_min: float
    q_max: float
    tau: float

    def normalise(self, q: np.ndarray) -> np.ndarray:
        """The normalised success score ``Q~`` in [0, 1] (a float for a float)."""
        span = max(self.q_max - self.q_min, 1e-6)
        if isinstance(q, float):  # the policy tick's single score, without NumPy's overhead
            return min(max((q - self.q_min) / span, 0.0), 1.0) if q == q else q
        return np.clip((np.asarray(q, dtype=np.float64) - self.q_min) / span, 0.0, 1.0)

    def to_dict(self) -> dict:
        """JSON-ready."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> Calibration:
        """From :meth:`to_dict`, checked."""
        try:
            cal = cls(float(data["q_min"]), float(data["q_max"]), float(data["tau"]))
        except (KeyError, TypeError, ValueError) as error:
            raise CheckpointError(
                f"calibration needs numbers q_min, q_max, tau ({error})"
            ) from None
        if not (np.isfinite([cal.q_min, cal.q_max, cal.tau]).all() and cal.q_max > cal.q_min):
            raise CheckpointError(f"calibration is not usable: {cal}")
        return cal


def calibrate(
    q: np.ndarray, success: np.ndarray, low: float, high: float, tau_quantile: float
) -> Calibration:
    """From training-set scores ``q`` of the data actions and each frame's outcome:
    ``Q_min``, ``Q_max`` at the ``low``/``high`` quantiles of all scores and ``tau`` at the
    ``tau_quantile`` of the successful frames' normalised scores."""
    q = np.asarray(q, dtype=np.float64)
    q_min, q_max = np.quantile(q, [low, high])
    if q_max - q_min < 1e-6:
        q_max = q_min + 1e-6
    partial = Calibration(float(q_min), float(q_max), 0.0)
    wins = partial.normalise(q[np.asarray(success, dtype=bool)])
    tau = float(np.quantile(wins, tau_quantile)) if wins.size else 0.5
    return Calibration(float(q_min), float(q_max), tau)
