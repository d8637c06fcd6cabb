"""NumPy's C entry points without their Python wrappers, for the real-time path.

A servo tick is a dozen NumPy calls on (2, 7) arrays and a policy tick a few dozen on
vectors, so each call's entry cost is most of their time. ``np.einsum``, ``np.clip`` and
``np.linalg.solve`` are Python wrappers (argument checks, dispatch) around a C einsum, a
clip ufunc and a LAPACK gufunc, about 1-3 us each. Where this NumPy has those, they are
called directly: the same C code, so the same arithmetic bit for bit (a test compares
them); elsewhere the public functions, which give the same results more slowly.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np


def _private(*paths: str) -> Any:
    """The first of ``numpy.<path>`` that this NumPy has (2.x names its internals
    ``_core``, 1.26 ``core``), or None."""
    for path in paths:
        found: Any = np
        for part in path.split("."):
            found = getattr(found, part, None)
            if found is None:
                break
        else:
            return found
    return None


_c_einsum = _private("_core.multiarray.c_einsum", "core.multiarray.c_einsum")
einsum: Callable[..., Any] = _c_einsum if callable(_c_einsum) else np.einsum

_clip_ufunc = _private("_core.umath.clip", "core.umath.clip")
clip: Callable[..., Any] = _clip_ufunc if isinstance(_clip_ufunc, np.ufunc) else np.clip

_solve1 = _private("linalg._umath_linalg.solve1")


def solve_vector(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.linalg.solve(a, b)`` for one square float64 matrix ``a`` and vector ``b``
    (a singular ``a`` gives NaN or inf here where the public function raises)."""
    if _solve1 is None:
        return np.linalg.solve(a, b)
    return _solve1(a, b, signature="dd->d")
