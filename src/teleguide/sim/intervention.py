"""An expert who watches an episode and takes the leaders over when it goes wrong.

Human-gated interventions (HG-DAgger: Kelly et al. 2019; Intervention Weighted
Regression: Mandlekar et al. 2020; Sirius: Liu et al. 2022): a second person stands by a
novice's station, watches the task through the same eyes an operator has (its own
perception: delay, bias and noise of its skill, no simulator truth), and when its own
judgement says the step is going wrong it takes both handles and does the step itself,
handing back once the step is done. The episode's frames then show what a *different
command* does at the novice's own states, which teleoperation alone never shows: the
commands of one operator are nearly a function of the state.

The judgement, :meth:`Watcher.judge`: on a careful step of the script (``speed_scale``
< 1, the insertions and placings) that goes down or up (as the watcher sees it when the
step begins: more of the way to go is vertical than across), within ``approach`` of the
step's end, the horizontal offset between where the step puts the tool (its target, from
what the watcher sees) and where the watcher sees the tool is, low-passed over
``confirm_s``, above ``takeover_error``. A step that slides across (a side grasp, a pull)
is not judged: its offset across is the way still to go, not an error. The watcher's
misjudgement of where things are is the same for every object it sees, so an offset
*between* two things it reads to its per-look noise; the novice, who aims its own hand at
what it sees, carries its misjudgement into the hole.

While it holds the leaders, the watcher's hands are the ones on them (its own impedance
and trigger); the novice's eyes keep watching. It hands back when the step it took over
at is done (its script has moved past it), and the novice takes that next step up from
where the leaders are.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from teleguide.arms import SIDES
from teleguide.errors import ConfigError, check_name
from teleguide.sim.hand import Hands
from teleguide.sim.operator import ArmOperator

WATCHERS = ("expert",)  # who may watch and take over


@dataclass(frozen=True)
class InterventionConfig:
    """Who watches and when it takes over. Units: m, s."""

    watcher: str = "expert"  # the skill of the person who takes over
    # The offset (m, horizontal) of the tool from where a careful step puts it, as the
    # watcher sees it, that makes it take over: the peg's clearance is 2 mm behind a 4 mm
    # chamfer, and a cup's target is 1 cm across.
    takeover_error: float = 0.003
    approach: float = 0.03  # m above the step's end within which it judges
    confirm_s: float = 0.2  # s, the low-pass of the offset (a person does not jump)

    def __post_init__(self) -> None:
        check_name("watcher", self.watcher, WATCHERS)
        for name in ("takeover_error", "approach", "confirm_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"InterventionConfig.{name} must be > 0; got {value}")


class Watcher:
    """The watching person: its own two hands for the leaders (their arms following the
    same script, seeing through their own perception), and the rule that hands the
    leaders from one person to the other."""

    def __init__(self, config: InterventionConfig, hands: Hands) -> None:
        arms = hands.arms
        if [a.side for a in arms] != list(SIDES):
            raise ValueError(f"a watcher has one arm per side {list(SIDES)}")
        if any(a.p.skill != config.watcher for a in arms):
            raise ValueError(f"the watcher's arms must be of skill {config.watcher}")
        self.config = config
        self.arms = arms
        self.hands = hands
        self.acting = False  # whether the watcher holds the leaders now
        self.takeovers = 0
        self.log: list[tuple[float, str, int]] = []  # (time, side, step) of each takeover
        self._offset = np.zeros(len(SIDES))  # low-passed offsets it sees, m
        self._t_last: float | None = None
        self._step: tuple[int, int] | None = None  # (side, step index) it took over at
        # Per side, the step it last saw begin (index, backing off) and whether that step
        # goes down or up.
        self._seen_step: list[tuple[int, bool] | None] = [None] * len(SIDES)
        self._vertical = [False] * len(SIDES)

    def offsets(self, t: float, novice: list[ArmOperator]) -> np.ndarray:
        """The horizontal offset (m) the watcher sees, per side, between where the novice's
        careful step puts the tool and where the tool is (0 where it does not judge)."""
        out = np.zeros(len(SIDES))
        for i, (mine, theirs) in enumerate(zip(self.arms, novice, strict=True)):
            seen = mine.perceived(t)
            if seen is None or theirs.index < 0 or theirs.done:
                continue
            step = theirs.waypoint
            tool = seen.get(f"{theirs.side}_tcp")
            if step.speed_scale >= 1.0 or not step.track or tool is None:
                continue
            error = step.target(seen) - tool
            across = math.hypot(float(error[0]), float(error[1]))
            step_key = (theirs.index, theirs.backing_off)
            if self._seen_step[i] != step_key:  # a step begins: which way does it go?
                self._seen_step[i] = step_key
                self._vertical[i] = abs(float(error[2])) >= across
            if self._vertical[i] and abs(float(error[2])) < self.config.approach:
                out[i] = across
        return out

    def judge(self, t: float, novice: Hands, q_l: np.ndarray) -> Hands:
        """Look at the episode at ``t`` (the leaders at ``q_l``, one row per side) and hand
        the leaders over where the rule says; returns the hands that hold them now."""
        dt = 0.0 if self._t_last is None else t - self._t_last
        self._t_last = t
        if self.acting:
            side, index = self._step  # type: ignore[misc]
            mine = self.arms[side]
            if mine.gave_up_at is None and (mine.done or mine.index > index):
                self._hand_over(t, self.arms, novice.arms, q_l)
                novice.take_hold(q_l)
                self.acting, self._step = False, None
                self._offset[:] = 0.0
                return novice
            return self.hands
        seen = self.offsets(t, novice.arms)
        alpha = min(1.0, dt / self.config.confirm_s)
        self._offset += alpha * (seen - self._offset)
        self._offset[seen == 0.0] = 0.0  # a step it does not judge starts afresh
        wrong = self._offset > self.config.takeover_error
        if not wrong.any() or any(a.backing_off for a in novice.arms):
            return novice
        side = int(np.argmax(self._offset))
        self._step = (side, novice.arms[side].index)
        self._hand_over(t, novice.arms, self.arms, q_l)
        self.hands.take_hold(q_l)
        self.acting = True
        self.takeovers += 1
        self.log.append((t, SIDES[side], self._step[1]))
        return self.hands

    @staticmethod
    def _hand_over(
        t: float, giving: list[ArmOperator], taking: list[ArmOperator], q_l: np.ndarray
    ) -> None:
        """``taking`` takes each leader up at the step ``giving`` is on, with the trigger
        as it is, and the progress the two hands coordinate by."""
        for side in SIDES:
            taking[0].progress[side] = giving[0].progress[side]
        for arm, other, q in zip(taking, giving, q_l, strict=True):
            arm.take_up(t, q, max(other.index, 0), other.retries, other.grip)
