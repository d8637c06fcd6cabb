"""Joint coupling between a leader and its follower: ``q_f = S q_l + q_0``.

``S`` is diagonal (a sign and an optional scale per joint), as for GELLO/FACTR-style
kinematically matched leaders; the follower side is clamped to its joint limits less a
margin, so a leader pushed past a limit never commands the follower into one.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from teleguide.arms import N_JOINTS


@dataclass(frozen=True)
class JointCoupling:
    """Per-joint map from leader to follower angles, and back."""

    signs: tuple[float, ...] = (1.0,) * N_JOINTS
    scales: tuple[float, ...] = (1.0,) * N_JOINTS
    offsets: tuple[float, ...] = (0.0,) * N_JOINTS  # q_0, rad
    follower_lower: tuple[float, ...] = (-np.inf,) * N_JOINTS
    follower_upper: tuple[float, ...] = (np.inf,) * N_JOINTS
    limit_margin: float = 0.02  # rad kept clear of the follower's limits
    # Caches set in __post_init__ from the fields above: not constructor arguments, and
    # left out of repr, equality and hashing, which the tuples above already define.
    _gain: np.ndarray = field(init=False, repr=False, compare=False)
    _q0: np.ndarray = field(init=False, repr=False, compare=False)
    _lo: np.ndarray = field(init=False, repr=False, compare=False)
    _hi: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        n = len(self.signs)
        for name in ("scales", "offsets", "follower_lower", "follower_upper"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"{name} has {len(getattr(self, name))} entries, expected {n}")
        if any(s not in (-1.0, 1.0) for s in self.signs):
            raise ValueError("signs must be +1 or -1")
        if any(not np.isfinite(s) or s <= 0 for s in self.scales):
            raise ValueError("scales must be finite and positive")
        # Arrays cached once: these maps run every servo tick.
        gain = np.asarray(self.signs, dtype=float) * np.asarray(self.scales, dtype=float)
        lo = np.asarray(self.follower_lower, dtype=float) + self.limit_margin
        hi = np.asarray(self.follower_upper, dtype=float) - self.limit_margin
        for name, value in (("_gain", gain), ("_q0", np.asarray(self.offsets, float))):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "_lo", lo)
        object.__setattr__(self, "_hi", hi)

    @property
    def gain(self) -> np.ndarray:
        """Diagonal of ``S`` (signs times scales)."""
        return self._gain.copy()

    @property
    def follower_range(self) -> tuple[np.ndarray, np.ndarray]:
        """The follower angles the map clamps to: the limits less the margin."""
        return self._lo.copy(), self._hi.copy()

    def to_follower(self, q_leader: np.ndarray) -> np.ndarray:
        """Follower joint target for leader angles, clamped inside the follower's limits."""
        q = self._gain * q_leader + self._q0
        np.maximum(q, self._lo, out=q)
        return np.minimum(q, self._hi, out=q)

    def to_leader(self, q_follower: np.ndarray) -> np.ndarray:
        """Leader angles that map to ``q_follower``: ``S^-1 (q_f - q_0)``."""
        return (np.asarray(q_follower, dtype=float) - self._q0) / self._gain

    def velocity_to_follower(self, dq_leader: np.ndarray) -> np.ndarray:
        """``S dq_l``: increments and velocities map without the offset."""
        return self._gain * dq_leader

    def velocity_to_leader(self, dq_follower: np.ndarray) -> np.ndarray:
        """``S^-1 dq_f``, used to render follower-side increments on the leader."""
        return np.asarray(dq_follower, dtype=float) / self._gain

    def torque_to_leader(self, tau_follower: np.ndarray) -> np.ndarray:
        """``S^T tau_f``: the power-consistent map of joint torques back to the leader."""
        return self._gain * tau_follower

    @classmethod
    def matched(cls, lower: np.ndarray, upper: np.ndarray) -> JointCoupling:
        """Identity coupling of a kinematically matched leader, with the follower's limits."""
        n = len(lower)
        return cls(
            signs=(1.0,) * n,
            scales=(1.0,) * n,
            offsets=(0.0,) * n,
            follower_lower=tuple(float(x) for x in lower),
            follower_upper=tuple(float(x) for x in upper),
        )


class StackedCoupling:
    """Several couplings applied to the rows of one array, one row per arm: the servo
    loop maps both arms with one call per operation instead of one per arm."""

    def __init__(self, couplings: list[JointCoupling]) -> None:
        if not couplings or len({len(c.signs) for c in couplings}) != 1:
            raise ValueError("stack at least one coupling, all with one joint count")
        self.gain = np.stack([c.gain for c in couplings])
        self._q0 = np.stack([np.asarray(c.offsets, dtype=float) for c in couplings])
        self._lo = np.stack([c.follower_range[0] for c in couplings])
        self._hi = np.stack([c.follower_range[1] for c in couplings])

    def to_follower(self, q_leader: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Row-wise :meth:`JointCoupling.to_follower` into ``out``."""
        np.multiply(self.gain, q_leader, out=out)
        out += self._q0
        np.maximum(out, self._lo, out=out)
        return np.minimum(out, self._hi, out=out)
