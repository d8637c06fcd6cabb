"""How fast an operator dares to go in a careful segment, from what it sees and feels.

People trade speed for accuracy: the time to reach a target grows with the uncertainty
of the hand's endpoint relative to the target's tolerance (Fitts 1954; Meyer et al.
1988; Harris & Wolpert 1998), and with the lag of the display they steer by (MacKenzie
& Ware 1993). They also slow into a contact they feel (a guarded move). The operator's
eyes report its own tool, and :class:`CarefulPace` compares each report with where the
operator meant the tool to be when the image was taken. The scatter of that comparison
from look to look is the jitter it sees (its own perception noise, and any shaking of a
teleoperated image); its recent size is the lag and tracking error it sees. Together
they set the pace of careful segments between the skill's bounds. Nothing here knows
which teleoperation method runs: a noisier image or a lagging follower slows any
operator the same way.
"""

from __future__ import annotations

import math

import numpy as np

from teleguide.errors import ConfigError


class CarefulPace:
    """The speed factor of careful segments (1 = the script's speed), updated each look.

    ``reference`` (m) is the per-axis endpoint uncertainty at which the operator moves at
    the script's speed; ``bounds`` the factor's range; ``time_constant`` (s) how quickly
    the estimates, and the factor, follow what it sees; ``contact_feel`` (Nm) the felt
    resistance it notices as contact; ``contact_slowdown`` the factor it keeps, once it
    has felt contact, for the rest of that careful segment.
    """

    def __init__(
        self,
        reference: float,
        bounds: tuple[float, float],
        time_constant: float,
        contact_feel: float,
        contact_slowdown: float,
    ) -> None:
        if not (reference > 0 and 0 < bounds[0] <= bounds[1] and time_constant > 0):
            raise ConfigError(
                f"pace needs reference > 0, 0 < min <= max and time_constant > 0; got "
                f"{reference}, {bounds}, {time_constant}"
            )
        self.reference, self.bounds, self.time_constant = reference, bounds, time_constant
        self.contact_feel, self.contact_slowdown = contact_feel, contact_slowdown
        # Start from the uncertainty of the reference: no evidence yet either way.
        self.jitter_var = reference**2  # m^2 per axis, look-to-look scatter
        self.error_sq = 0.0  # m^2 per axis, recent mean square of the seen error
        self.factor = 1.0
        self.touched = False  # contact felt in the current careful segment
        self._last_error: np.ndarray | None = None
        self._t_last: float | None = None

    @property
    def uncertainty(self) -> float:
        """Per-axis endpoint uncertainty the operator perceives, m."""
        return math.sqrt(self.jitter_var + self.error_sq)

    def see(self, t: float, error: np.ndarray) -> None:
        """One look at its own tool: ``error`` is where it sees the tool minus where it
        meant it to be when the image was taken (m, world axes)."""
        if self._t_last is None or self._last_error is None:
            self._t_last, self._last_error = t, error.copy()
            return
        dt = t - self._t_last
        if dt <= 0:
            return
        alpha = 1.0 - math.exp(-dt / self.time_constant)
        step = error - self._last_error
        # Two independent looks differ by twice the per-axis variance, over three axes.
        self.jitter_var += alpha * (float(step @ step) / 6.0 - self.jitter_var)
        self.error_sq += alpha * (float(error @ error) / 3.0 - self.error_sq)
        self._t_last, self._last_error = t, error.copy()

    def begin_segment(self) -> None:
        """A new segment: contact is noticed afresh."""
        self.touched = False

    def step(self, dt: float, felt: float) -> float:
        """The factor for the next ``dt`` of a careful segment, given the resistance the
        hand feels now (Nm along its travel; 0 with nothing under the hand)."""
        if felt > self.contact_feel:
            self.touched = True
        lo, hi = self.bounds
        target = min(max(self.reference / max(self.uncertainty, 1e-9), lo), hi)
        if self.touched:
            target = max(target * self.contact_slowdown, 0.0)
        self.factor += (1.0 - math.exp(-dt / self.time_constant)) * (target - self.factor)
        return self.factor
