"""Index helpers for the servo path."""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import as_strided


def fast_index(idx: np.ndarray) -> slice | np.ndarray:
    """A slice when the indices are contiguous: a view, cheaper than fancy indexing
    every servo tick."""
    idx = np.asarray(idx)
    if idx.size and np.all(np.diff(idx) == 1):
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx


def grid_view(array: np.ndarray, idx: np.ndarray, what: str) -> np.ndarray:
    """``array[idx]`` as a view, for a 1-D ``array`` and indices on a regular grid:
    ``idx[i, j] = idx[0, 0] + i * a + j * b`` with steps ``a, b > 0``, as MuJoCo lays out
    the joints and actuators of arms built alike. Reading or writing both arms is then one
    copy, where ``take`` or fancy assignment costs about three times as much each servo
    tick. A view of a MuJoCo array stays valid as long as its ``MjData`` or ``MjModel``
    (MuJoCo never moves their buffers). Raises ``ValueError`` naming ``what`` otherwise.
    """
    idx = np.asarray(idx)
    first = int(idx.flat[0]) if idx.size else -1
    # The step along each axis: from the first entry to its neighbour on that axis.
    steps = [
        int(idx[(0,) * axis + (1,)].flat[0]) - first if n > 1 else 1
        for axis, n in enumerate(idx.shape)
    ]
    grid = first + sum(k * s for k, s in zip(np.indices(idx.shape), steps, strict=True))
    if not (
        array.ndim == 1
        and array.strides[0] == array.itemsize
        and first >= 0
        and min(steps, default=0) > 0
        and np.array_equal(grid, idx)
        and int(idx.max()) < len(array)
        and np.unique(idx).size == idx.size  # no entry twice: a write is unambiguous
    ):
        raise ValueError(f"{what} are not on a regular grid of a flat array: {idx.tolist()}")
    strides = tuple(s * array.itemsize for s in steps)
    return as_strided(array[first:], shape=idx.shape, strides=strides)
