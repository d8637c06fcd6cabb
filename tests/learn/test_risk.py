"""The failure warning's risk: the fitted combination, the smoothing, the uncertainty."""

from __future__ import annotations

import numpy as np
import pytest

from teleguide.errors import CheckpointError
from teleguide.learn.risk import Risk, _logit, fit_combination


def test_the_combination_recovers_known_weights():
    rng = np.random.default_rng(0)
    q_norm, p_fail = rng.uniform(0, 1, 20_000), rng.uniform(0.01, 0.99, 20_000)
    b, w_q, w_p = -1.0, 3.0, 0.5
    chance = 1 / (1 + np.exp(-(b + w_q * (1 - q_norm) + w_p * _logit(p_fail))))
    y = (rng.uniform(size=chance.size) < chance).astype(float)
    fitted = fit_combination(q_norm, p_fail, y, l2=0.0)
    np.testing.assert_allclose(fitted, (b, w_q, w_p), atol=0.15)
    risk = Risk(name="combined", weights=fitted)
    np.testing.assert_allclose(risk.raw(q_norm, p_fail), chance, atol=0.05)


def test_one_noisy_frame_does_not_reach_a_threshold_a_held_rise_does():
    risk, fps = Risk(name="q", smoothing_s=0.2), 25
    spike, held = np.zeros(50), np.zeros(50)
    spike[20], held[20:] = 1.0, 1.0
    assert risk.smooth(spike, fps).max() < 0.2
    assert risk.smooth(held, fps)[-1] > 0.99
    np.testing.assert_array_equal(Risk(name="q", smoothing_s=0).smooth(spike, fps), spike)


def test_disagreement_beyond_the_training_data_raises_the_risk():
    risk = Risk(name="q", uncertainty_ref=0.1)
    q_norm = np.full(4, 0.9)  # a confident score: raw risk 0.1
    disagreement = np.array([0.05, 0.1, 0.15, 0.3])
    np.testing.assert_allclose(risk.raw(q_norm, None, disagreement), [0.1, 0.1, 0.55, 1.0])
    np.testing.assert_allclose(Risk(name="q").raw(q_norm, None, disagreement), 0.1)


def test_a_risk_reads_back_and_a_bad_one_is_refused():
    risk = Risk(name="combined", weights=(0.1, 2.0, 0.3), uncertainty_ref=0.05, threshold=0.4)
    assert Risk.from_dict(risk.to_dict()) == risk
    with pytest.raises(CheckpointError, match="unknown risk 'magic'"):
        Risk.from_dict({**risk.to_dict(), "name": "magic"})
    with pytest.raises(CheckpointError, match="risk needs"):
        Risk.from_dict({"name": "q"})
    on_ensemble = Risk(name="aux", failure="ensemble", disagreement="ensemble")
    assert Risk.from_dict(on_ensemble.to_dict()) == on_ensemble
    with pytest.raises(CheckpointError, match="unknown failure 'oracle'; expected head or"):
        Risk.from_dict({**risk.to_dict(), "failure": "oracle"})
    older = {k: v for k, v in risk.to_dict().items() if k not in ("failure", "disagreement")}
    assert Risk.from_dict(older) == risk  # a risk file from before the ensemble


def test_either_warns_where_either_scaled_signal_reaches_its_own_alarm():
    risk = Risk(name="either", weights=(0.0, 1 / 0.4, 1 / 0.2))  # alarms at 0.4 and 0.2
    q_norm = np.array([0.9, 0.5, 0.9, 0.5])  # 1 - Q~: 0.1, 0.5 (over its alarm), 0.1, 0.5
    p_fail = np.array([0.05, 0.05, 0.3, 0.3])  # p^(H): under, under, over, over
    np.testing.assert_allclose(risk.raw(q_norm, p_fail), [0.25, 1.25, 1.5, 1.5])
    assert list(risk.raw(q_norm, p_fail) >= 1.0) == [False, True, True, True]
    assert Risk.from_dict(risk.to_dict()) == risk
