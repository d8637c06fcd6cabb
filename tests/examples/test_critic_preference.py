"""The critic-preference example scores pushes toward and away from the goal on the
checkpoint's own held-out frames."""

import json
from dataclasses import replace

import numpy as np

from teleguide.learn.export import NumpyModel


def test_rows_are_scores_of_the_held_out_approach(load_example, tiny_model):
    example = load_example("critic_preference")
    args = example.Args("peg_insert", tiny_model)
    rows = example.preference(args)
    held = json.loads((tiny_model / "config.json").read_text())["dataset"]["heldout_episodes"]
    assert held and len(rows) > 0 and rows.shape[1] == 4 and np.isfinite(rows).all()
    # The command's own score is the model's score of the recorded frame.
    assert np.abs(rows[:, 1]).max() <= NumpyModel.load(tiny_model).q_bound
    # With no push the two scores meet.
    small = example.preference(replace(args, speed=1e-9))
    np.testing.assert_allclose(small[:, 0], 0.0, atol=1e-4)
    np.testing.assert_allclose(small[:, 1:], rows[:, 1:])


def test_the_state_explains_a_share_of_the_commands(load_example, tiny_model):
    example = load_example("critic_preference")
    share = example.explained_by_state(example.Args("peg_insert", tiny_model))
    assert np.isfinite(share) and share <= 1.0
