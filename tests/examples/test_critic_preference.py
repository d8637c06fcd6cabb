"""The critic-preference example scores pushes toward and away from the goal on the
checkpoint's own held-out frames, and measures how much of the commands the state
predicts."""

import json
from dataclasses import replace

import numpy as np


def test_rows_are_scores_of_the_held_out_approach(load_example, tiny_model):
    example = load_example("critic_preference")
    args = example.Args("peg_insert", tiny_model)
    dataset, train, heldout = example.split(args)
    info = json.loads((tiny_model / "config.json").read_text())["dataset"]
    assert (train, heldout) == (info["train_episodes"], info["heldout_episodes"])
    rows = example.preference(args, dataset, heldout)
    assert len(rows) > 0 and rows.shape[1] == 5 and np.isfinite(rows).all()
    # With no push the two scores meet, and nothing else depends on the push.
    small = example.preference(replace(args, speed=1e-9), dataset, heldout)
    np.testing.assert_allclose(small[:, 0], 0.0, atol=1e-4)
    np.testing.assert_allclose(small[:, 1:], rows[:, 1:])
    # The chunk critic on the same frames; the last column says where the chunk
    # direction kept the operator's command.
    chunk = example.preference(replace(args, critic="chunk"), dataset, heldout)
    assert chunk.shape == rows.shape and np.isfinite(chunk).all()
    assert set(np.unique(chunk[:, 4])) <= {0.0, 1.0}
    np.testing.assert_allclose(chunk[:, 3], rows[:, 3])  # the operator's own speed


def test_the_linear_share_is_one_for_a_linear_command_and_none_for_noise(load_example):
    example = load_example("critic_preference")
    rng = np.random.default_rng(0)
    x, x_held = rng.normal(size=(500, 6)), rng.normal(size=(200, 6))
    w = rng.normal(size=(6, 3))
    assert example.linear_share(x, x @ w, x_held, x_held @ w) > 0.999
    noise = example.linear_share(x, rng.normal(size=(500, 3)), x_held, rng.normal(size=(200, 3)))
    assert noise < 0.05


def test_the_state_explains_a_share_of_the_dataset_commands(load_example, tiny_model):
    example = load_example("critic_preference")
    share = example.explained_by_state(*example.split(example.Args("peg_insert", tiny_model)))
    assert np.isfinite(share) and share <= 1.0
