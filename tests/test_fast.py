"""The real-time path's direct NumPy entry points give the public functions' numbers."""

import numpy as np
import pytest

from teleguide import _fast


@pytest.mark.parametrize("shape", [(2, 7), (3, 2, 3), (1, 1)])
def test_einsum_and_clip_are_the_public_functions_bit_for_bit(shape):
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=shape), rng.normal(size=shape)
    subscripts = "...k,...k->..."
    assert np.array_equal(_fast.einsum(subscripts, x, y), np.einsum(subscripts, x, y))
    out = np.empty(shape)
    _fast.clip(x, -0.5, 0.5, out=out)
    assert np.array_equal(out, np.maximum(np.minimum(x, 0.5), -0.5))


def test_solve_vector_is_the_public_solve_bit_for_bit():
    rng = np.random.default_rng(1)
    for _ in range(50):
        a = rng.normal(size=(3, 3)) + 3 * np.eye(3)
        b = rng.normal(size=3)
        assert np.array_equal(_fast.solve_vector(a, b), np.linalg.solve(a, b))


def test_the_servo_tick_uses_the_direct_entry_points_where_numpy_has_them():
    """Where this NumPy has them (2.x does), the direct ones are taken, not the wrappers:
    otherwise the servo tick's latency goal rests on nothing."""
    assert _fast.einsum is not np.einsum and _fast.clip is not np.clip
