"""The actor-direction example runs on a trained model and measures in the approach."""

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

EXAMPLE = Path(__file__).parents[2] / "examples" / "actor_direction.py"


def _example():
    spec = importlib.util.spec_from_file_location("actor_direction", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def test_a_guided_peg_trial_gives_speeds_toward_the_hole(tiny_model):
    example = _example()
    skill, rows = example.trial((example.Args("peg_insert", tiny_model, trials=1), 0))
    assert skill == "intermediate"
    assert rows and np.isfinite(rows).all()
    # The operator closes on the hole it sees; the measure must see that too.
    assert np.mean([operator for _, operator in rows]) > 0


def test_the_error_resamples_whole_trials():
    example = _example()
    steady = [np.full((50, 2), v) for v in (1.0, 1.0, 1.0)]
    spread = [np.full((50, 2), v) for v in (-9.0, 1.0, 11.0)]
    (mean, _), (error, _) = example.pooled_mean_and_error(steady)
    assert mean == 1.0 and error == 0.0
    (mean, _), (error, _) = example.pooled_mean_and_error([*spread, np.zeros((0, 2))])
    # Frame by frame, 150 samples would give about 0.67; three trials give about 4.7.
    assert mean == pytest.approx(1.0) and 3.0 < error < 7.0
