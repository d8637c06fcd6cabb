"""Views of MuJoCo's buffers at both arms' entries."""

import numpy as np
import pytest

from teleguide._indexing import grid_view


@pytest.mark.parametrize(
    "idx",
    [
        [[0, 1, 2], [9, 10, 11]],  # two arms' joints, fingers between
        [[2, 4, 6], [18, 20, 22]],  # servos interleaved with dampers
        [7, 15],  # one entry per arm
        [[0, 2], [1, 3]],
    ],
)
def test_a_grid_view_reads_and_writes_what_fancy_indexing_does(idx):
    array = np.arange(40.0)
    idx = np.array(idx)
    view = grid_view(array, idx, "entries")
    assert np.array_equal(view, array[idx]) and np.shares_memory(view, array)
    view[...] = -1.0
    assert np.all(array[idx] == -1.0) and np.count_nonzero(array == -1.0) == idx.size


@pytest.mark.parametrize("idx", [[3, 1], [[0, 1], [1, 2]], [[0, 1], [5, 7]], [39, 40]])
def test_indices_off_a_regular_grid_are_refused(idx):
    with pytest.raises(ValueError, match="regular grid"):
        grid_view(np.arange(40.0), np.array(idx), "entries")
