"""Index helpers for the servo path."""

from __future__ import annotations

import numpy as np


def fast_index(idx: np.ndarray) -> slice | np.ndarray:
    """A slice when the indices are contiguous: a view, cheaper than fancy indexing
    every servo tick."""
    idx = np.asarray(idx)
    if idx.size and np.all(np.diff(idx) == 1):
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx
