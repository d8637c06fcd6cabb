"""examples/gripper_push.py: a held part gives way along the closing axis, springily and
then faster at the force limit, and not across it below the pads' friction."""

import numpy as np


def test_the_closing_axis_gives_and_friction_holds_across(load_example):
    example = load_example("gripper_push")
    along = example.displacement(np.array([0.0, 1.0, 0.0]), 60.0)
    across = example.displacement(np.array([1.0, 0.0, 0.0]), 20.0)
    assert 0.5e-3 < along[0] < along[1] < along[2]  # 15, 30, 60 N: it moves, more and more
    assert along[2] > 2.5 * along[1]  # at a finger's force limit it gives faster
    assert np.abs(across).max() < 0.5e-3  # 5-20 N across: the pads hold it
