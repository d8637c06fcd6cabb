"""An operator's script: tool waypoints relative to what it sees, how it retries a step
it can see it missed, and the minimum-jerk timing it moves by.

Tasks write these (:meth:`teleguide.sim.tasks.base.Task.script`); an
:class:`teleguide.sim.operator.ArmOperator` follows them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Waypoint:
    """A tool target computed from perceived objects, and the trigger state on arrival.

    ``target`` maps the perceived scene (name -> world position) to a world tool
    position. ``after`` holds the segment until the other hand has completed its
    waypoint of that index (two hands coordinate by watching each other).
    """

    target: Callable[[dict[str, np.ndarray]], np.ndarray]
    grip: float  # trigger closure to hold from arrival on (0 released, 1 squeezed)
    dwell: float = 0.3  # s to stay before moving on
    rot: np.ndarray | None = None  # tool rotation in the arm's base frame; None: default
    after: tuple[str, int] | None = None
    speed_scale: float = 1.0  # < 1 for careful segments (insertions, placing)
    # Re-aim at the target while moving. Off for moves relative to the hand's own
    # position (lift by 10 cm), which would otherwise run away.
    track: bool = True
    # The hand expects to push here (holding a box down, carrying a lid, pulling a cap):
    # resistance stops it pressing on but does not make it back away.
    expect_contact: bool = False
    # What the operator does when it sees this step missed in a way it can undo.
    retry: Retry | None = None
    # The turn (a world rotation vector, rad) that would set what the hand holds level,
    # as seen: while it tracks, the hand turns its wrist to take it out, as a person
    # holding a socket does when a push has tilted it in the fingers.
    level: Callable[[dict[str, np.ndarray]], np.ndarray] | None = None


@dataclass(frozen=True)
class Retry:
    """A recoverable miss at the end of a waypoint, and how the operator undoes it.

    ``missed`` reads the perceived scene from the hand's arrival at the waypoint on
    (through its dwell), or once resistance has blocked it for ``give_up_time``: True
    means the step visibly did not happen (a peg still on the rim, a cup set down beside
    the target). The operator then moves to ``back_off``, looks afresh (a new
    misjudgement of where things are, drawn as the first was) and starts again from
    waypoint ``resume``, up to ``max_attempts`` attempts. What cannot be undone (a
    tipped cup, a dropped pen) is the task's irreversible failure and ends the episode
    at once, whatever the operator intends.
    """

    missed: Callable[[dict[str, np.ndarray]], bool]
    back_off: Waypoint
    resume: int
    cause: str  # the episode's failure cause when attempts run out


def min_jerk(s: float) -> float:
    """Minimum-jerk time scaling on [0, 1]."""
    s = min(max(s, 0.0), 1.0)
    return s**3 * (10 - 15 * s + 6 * s**2)
