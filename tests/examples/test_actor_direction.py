"""The actor-direction example runs on a trained model and measures in the approach."""

import numpy as np
import pytest


def test_a_guided_peg_trial_gives_speeds_toward_the_hole(load_example, tiny_model):
    example = load_example("actor_direction")
    skill, rows = example.trial((example.Args("peg_insert", tiny_model, trials=1), 0))
    assert skill == "intermediate"
    assert rows and np.isfinite(rows).all()
    # The operator closes on the hole it sees; the measure must see that too.
    assert np.mean([operator for _, operator in rows]) > 0


def test_the_error_resamples_whole_trials(load_example):
    example = load_example("actor_direction")
    steady = [np.full((50, 2), v) for v in (1.0, 1.0, 1.0)]
    spread = [np.full((50, 2), v) for v in (-9.0, 1.0, 11.0)]
    (mean, _), (error, _) = example.pooled_mean_and_error(steady)
    assert mean == 1.0 and error == 0.0
    (mean, _), (error, _) = example.pooled_mean_and_error([*spread, np.zeros((0, 2))])
    # Frame by frame, 150 samples would give about 0.67; three trials give about 4.7.
    assert mean == pytest.approx(1.0) and 3.0 < error < 7.0
