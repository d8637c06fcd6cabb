"""Outcome labels from the operator: one key per episode, from a keyboard or a USB foot
pedal set to type the keys (a pedal is a keyboard to the host).

A :class:`LabelSource` gives keys two ways: :meth:`~LabelSource.poll` never waits (the
session loop calls it at the policy rate, to see the "now" key that marks the failure
frame and an outcome key that ends the episode early) and :meth:`~LabelSource.wait`
waits (for the label after an episode). :class:`TerminalLabels` reads the terminal
unbuffered; ``teleguide.hw.testing.labels.ScriptedLabels`` plays a script in tests.
"""

from __future__ import annotations

import os
import select
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from teleguide.errors import ConfigError, HardwareError


@dataclass(frozen=True)
class LabelKeys:
    """The keys of labelling, one character each, told apart whatever their case (a
    pedal's firmware or Caps Lock may send capitals)."""

    success: str = "s"
    failure: str = "f"
    discard: str = "d"  # the episode is not written
    quit: str = "q"  # no more episodes (during one: it ends, and is still labelled)
    now: str = "x"  # during an episode, "it failed here": the failure frame
    # During an episode, a second person (an expert watching) takes the leaders over, or
    # hands them back: recorded as ``intervention`` where the recording asks for it.
    intervene: str = "i"

    def __post_init__(self) -> None:
        keys = [self.success, self.failure, self.discard, self.quit, self.now, self.intervene]
        if any(len(k) != 1 or not k.isprintable() or k.isspace() for k in keys):
            raise ConfigError(f"LabelKeys must be single printable characters; got {keys}")
        if len({k.lower() for k in keys}) != len(keys):
            raise ConfigError(f"LabelKeys must be six different keys; got {keys}")

    @property
    def choices(self) -> str:
        """The prompt's list of what each key does."""
        return (
            f"{self.success} success, {self.failure} failure, {self.discard} discard, "
            f"{self.quit} quit"
        )

    def outcome(self, key: str) -> str | None:
        """``success``, ``failure``, ``discard`` or ``quit`` for ``key``, else None."""
        for name in ("success", "failure", "discard", "quit"):
            if key.lower() == getattr(self, name).lower():
                return name
        return None

    def is_now(self, key: str) -> bool:
        """Whether ``key`` is the "it failed here" key."""
        return key.lower() == self.now.lower()

    def is_intervene(self, key: str) -> bool:
        """Whether ``key`` is the "I take over / I hand back" key."""
        return key.lower() == self.intervene.lower()


class LabelSource(Protocol):
    """Keys from the operator."""

    def start_episode(self) -> None:
        """An episode begins: keys typed before it (a held pedal's repeats) are dropped."""

    def poll(self) -> str | None:
        """A key typed since the last call, or None; never waits."""

    def wait(self) -> str:
        """The next key typed, waiting for it."""


def ask_label(source: LabelSource, keys: LabelKeys, say: Callable[[str], None]) -> str:
    """Wait for an outcome key (``success``, ``failure``, ``discard`` or ``quit``); any
    other key is ignored with a one-line prompt repeating the choices, and whitespace
    (a pedal set to type Enter after its key) silently."""
    while True:
        key = source.wait()
        outcome = keys.outcome(key)
        if outcome is not None:
            return outcome
        if not key.isspace():
            say(f"{key!r} is not a label: {keys.choices}")


class TerminalLabels:
    """Keys from a terminal (stdin by default), one at a time as typed: the terminal is
    put in cbreak mode (no line buffering, no echo; Ctrl-C still interrupts) on entering
    and restored on leaving, however the block leaves."""

    def __init__(self, fd: int | None = None) -> None:
        self.fd = sys.stdin.fileno() if fd is None else fd
        self._saved: list[Any] | None = None

    def __enter__(self) -> TerminalLabels:
        import termios
        import tty

        try:
            self._saved = termios.tcgetattr(self.fd)
        except termios.error:
            raise ConfigError(
                "labelling needs a terminal (or a pedal typing into one); stdin is not one"
            ) from None
        tty.setcbreak(self.fd)
        return self

    def __exit__(self, *exc: object) -> None:
        import termios

        if self._saved is not None:
            termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved)
            self._saved = None

    def start_episode(self) -> None:
        import termios

        termios.tcflush(self.fd, termios.TCIFLUSH)

    def poll(self) -> str | None:
        ready, _, _ = select.select([self.fd], [], [], 0.0)
        return (self._read() or None) if ready else None  # "" at the end of input

    def wait(self) -> str:
        select.select([self.fd], [], [])
        key = self._read()
        if not key:
            raise HardwareError("the operator's terminal closed before the episode's label")
        return key

    def _read(self) -> str:
        return os.read(self.fd, 1).decode("utf-8", errors="replace")
