"""Where a benchmark's wall time goes: the physics, the simulated operator, the rest.

The speed benchmarks time these functions (each call wrapped in two clock reads, about a
microsecond per episode tick in all) and report the rest of the wall time as the rest:
the servo path's Python and NumPy, the policy-rate frames and checks.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from teleguide.data.writer import DatasetWriter
from teleguide.sim.backend import SimPlatform
from teleguide.sim.hand import Hands
from teleguide.sim.rollout import EpisodeRun

# The functions timed, under the name of their part: both worlds' steps and the contact
# torque; the operator's eyes and plans (with the hands' co-contraction and impedance);
# a collection's dataset writer.
PARTS: dict[str, list[tuple[type, str]]] = {
    "physics": [(SimPlatform, "step")],
    "operator": [(EpisodeRun, "look"), (Hands, "prepare")],
    "writing": [(DatasetWriter, "add_episode")],
}


@contextmanager
def timed_parts() -> Iterator[dict[str, float]]:
    """Seconds spent in each of :data:`PARTS` while the block runs (in this process)."""
    spent = dict.fromkeys(PARTS, 0.0)
    originals = []
    for part, functions in PARTS.items():
        for owner, name in functions:
            original = getattr(owner, name)
            originals.append((owner, name, original))
            setattr(owner, name, _timing(original, part, spent))
    try:
        yield spent
    finally:
        for owner, name, original in originals:
            setattr(owner, name, original)


def _timing(function: Callable, part: str, spent: dict[str, float]) -> Callable:
    def timed(*args, **kwargs):
        start = time.perf_counter()
        try:
            return function(*args, **kwargs)
        finally:
            spent[part] += time.perf_counter() - start

    return timed
