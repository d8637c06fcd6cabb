"""AUROC, lead time and false alarms on hand-made scores."""

from __future__ import annotations

import numpy as np
import pytest

from teleguide.learn.metrics import auroc, lead_time, longest_warning, warning_quality


def test_auroc_known_values():
    assert auroc([2, 3], [0, 1]) == 1.0
    assert auroc([0, 1], [2, 3]) == 0.0
    assert auroc([1, 1], [1, 1]) == 0.5
    rng = np.random.default_rng(0)
    assert auroc(rng.normal(1, 1, 4000), rng.normal(0, 1, 4000)) == pytest.approx(0.76, abs=0.02)


def test_lead_time_counts_the_last_unbroken_warning():
    risk = np.array([0, 1, 0, 1, 1, 1, 0.2])
    assert lead_time(risk, 5, 0.5, fps=10) == pytest.approx(0.2)  # frames 3..5
    assert lead_time(risk, 6, 0.5, fps=10) == 0.0  # quiet at the failure frame
    assert lead_time(np.ones(5), 4, 0.5, fps=10) == pytest.approx(0.4)


def test_false_alarms_need_a_long_enough_warning():
    assert longest_warning(np.array([1, 1, 0, 1, 1, 1]), 0.5) == 3
    fps = 10
    quiet, brief, long = np.zeros(20), np.zeros(20), np.zeros(20)
    brief[3:7] = 1  # 0.4 s
    long[3:10] = 1  # 0.7 s
    failed = np.r_[np.zeros(10), np.ones(10)]
    q = warning_quality([quiet, brief, long, failed], [None, None, None, 19], 0.5, 5, fps)
    assert q.false_alarm_rate == pytest.approx(1 / 3)
    assert q.lead_time_median_s == pytest.approx(0.9)
    assert q.auroc > 0.8
