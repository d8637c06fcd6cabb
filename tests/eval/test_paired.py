"""The paired comparison on constructed trials with known answers."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from teleguide.errors import DatasetError
from teleguide.eval.paired import (
    HORIZON_S,
    POOLED,
    mcnemar_one_sided,
    paired_rows,
    paired_summary,
    paired_table,
    pooled_rows,
    read_trials,
    restricted_mean_time,
    statistics_table,
)


def _trial(method, i, success, time_s, g=0.0, seed=None, task="peg"):
    return {
        "seed": 70_000 + i if seed is None else seed,
        "task": task,
        "method": method,
        "trial": i,
        "success": success,
        "time_s": time_s,
        "mean_g": g,
    }


def test_rescued_lost_and_the_time_over_trials_both_completed(tmp_path):
    trials = [
        _trial("factr", 0, True, 10.0),
        _trial("ours", 0, True, 11.0, 0.5),  # both: +1 s
        _trial("factr", 1, False, 30.0),
        _trial("ours", 1, True, 20.0, 0.5),  # rescued
        _trial("factr", 2, True, 12.0),
        _trial("ours", 2, False, 5.0, 0.2),  # lost
        _trial("factr", 3, True, 14.0),
        _trial("ours", 3, True, 11.0, 0.2),  # both: -3 s
        _trial("ours", 4, True, 9.0),  # no factr trial 4: not paired
    ]
    log = tmp_path / "trials.jsonl"
    log.write_text("".join(json.dumps(t) + "\n" for t in trials))
    (row,) = paired_rows(read_trials(tmp_path))
    assert (row.trials, row.successes, row.reference_successes) == (4, 3, 3)
    assert (row.rescued, row.lost) == (1, 1)
    assert row.paired_time_s == pytest.approx(-1.0)
    assert row.time_mean_s == pytest.approx(14.0) and row.reference_time_mean_s == pytest.approx(
        12.0
    )
    assert row.mean_g == pytest.approx(0.35)
    assert "| peg | ours | 3/4, 12.00 s | 3/4, 14.00 s | -1.00 s | 1 / 1 | 0.35 |" in paired_table(
        [row]
    )


def test_no_trial_both_completed_gives_no_paired_time():
    (row,) = paired_rows([_trial("factr", 0, False, 30.0), _trial("vr", 0, True, 20.0)])
    assert math.isnan(row.paired_time_s) and row.rescued == 1


def test_a_broken_log_names_its_line_but_a_cut_last_line_is_skipped(tmp_path):
    log = tmp_path / "trials.jsonl"
    first = json.dumps(_trial("factr", 0, True, 1.0))
    log.write_text(first + "\n{cut short\n" + first + "\n")
    with pytest.raises(DatasetError, match=r"trials.jsonl: line 2 is not a trial record"):
        read_trials(log)
    log.write_text(first + "\n{cut sho")  # a killed run
    assert len(read_trials(log)) == 1


def test_trials_of_other_seeds_are_not_paired():
    """A folder resumed with another seed range holds both; only the same seeds pair."""
    trials = [_trial("factr", 0, True, 10.0), _trial("ours", 0, True, 9.0, seed=400_000)]
    assert paired_rows(trials) == []


def test_mcnemar_is_the_exact_one_sided_binomial_tail():
    assert mcnemar_one_sided(5, 0) == 1 / 32  # all five discordant pairs rescued
    assert mcnemar_one_sided(0, 0) == 1.0  # no discordant pair: no evidence
    assert mcnemar_one_sided(3, 3) == 42 / 64 == 0.65625  # C(6,3..6) / 2^6
    assert mcnemar_one_sided(0, 4) == 1.0
    with pytest.raises(ValueError):
        mcnemar_one_sided(-1, 2)


@pytest.mark.parametrize("lost", [0, 1, 4, 10])
def test_mcnemar_falls_as_more_pairs_are_rescued(lost):
    p = [mcnemar_one_sided(rescued, lost) for rescued in range(15)]
    assert np.all(np.diff(p) < 0)
    assert p[0] == 1.0 and 0 < p[-1] < 1


def test_restricted_mean_time_counts_a_failure_and_a_late_success_as_the_horizon():
    trials = [
        _trial("ours", 0, True, 10.0),
        _trial("ours", 1, False, 12.0),  # failed early: the horizon all the same
        _trial("ours", 2, True, 45.0),  # finished after the horizon: the horizon
    ]
    assert HORIZON_S == 30.0
    assert restricted_mean_time(trials) == pytest.approx((10 + 30 + 30) / 3)
    assert restricted_mean_time(trials, horizon=50.0) == pytest.approx((10 + 50 + 45) / 3)
    refs = [_trial("factr", i, False, 60.0) for i in range(3)]
    (row,) = paired_rows(trials + refs)
    assert row.rmst_s == pytest.approx(70 / 3) and row.reference_rmst_s == pytest.approx(30.0)
    assert (row.rescued, row.lost, row.paired_trials) == (2, 0, 0)
    assert math.isnan(row.reference_time_mean_s) and row.time_std_s == pytest.approx(17.5)


def test_sct_weighs_each_success_by_the_fastest_on_its_trial():
    trials = [
        _trial("factr", 0, True, 10.0),  # the fastest: 1
        _trial("ours", 0, True, 20.0),  # twice as slow: 0.5
        _trial("vr", 0, False, 5.0),  # failed: 0, however early
        _trial("factr", 1, False, 30.0),
        _trial("ours", 1, True, 8.0),  # the only success on trial 1: 1
        _trial("vr", 1, True, 16.0),  # 0.5
    ]
    rows = {r.method: r for r in paired_rows(trials)}
    assert rows["ours"].reference_sct == pytest.approx((1 + 0) / 2)
    assert rows["ours"].sct == pytest.approx((0.5 + 1) / 2)
    assert rows["vr"].sct == pytest.approx((0 + 0.5) / 2)
    # A faster method in the same log lowers the others' SCT: it depends on who ran.
    faster = [*trials, _trial("gello", 0, True, 5.0)]
    rows = {r.method: r for r in paired_rows(faster)}
    assert rows["ours"].reference_sct == pytest.approx((0.5 + 0) / 2)
    assert rows["ours"].sct == pytest.approx((0.25 + 1) / 2)


def _two_tasks(seed=3):
    rng = np.random.default_rng(seed)
    trials = []
    for task, n in (("peg", 7), ("cup", 5)):
        for method in ("factr", "ours", "vr"):
            for i in range(n):
                success = bool(rng.random() < 0.6)
                trials.append(_trial(method, i, success, float(rng.uniform(5, 40)), task=task))
    return trials


def test_pooled_rows_take_all_tasks_pairs_together():
    trials = _two_tasks()
    rows = paired_rows(trials)
    pooled = {r.method: r for r in pooled_rows(trials)}
    assert set(pooled) == {"ours", "vr"}
    for method, p in pooled.items():
        per_task = [r for r in rows if r.method == method]
        assert p.task == POOLED and len(per_task) == 2
        for count in ("trials", "successes", "reference_successes", "rescued", "lost"):
            assert getattr(p, count) == sum(getattr(r, count) for r in per_task), count
        assert p.paired_trials == sum(r.paired_trials for r in per_task)
        assert p.mcnemar_p == mcnemar_one_sided(p.rescued, p.lost)
        for mean, weight in (
            ("rmst_s", "trials"),
            ("sct", "trials"),
            ("reference_rmst_s", "trials"),
            ("paired_time_s", "paired_trials"),
            ("time_mean_s", "successes"),
        ):
            weights = [getattr(r, weight) for r in per_task]
            values = [
                getattr(r, mean) if w else 0.0 for r, w in zip(per_task, weights, strict=True)
            ]
            assert getattr(p, mean) == pytest.approx(np.average(values, weights=weights)), mean
    summary = paired_summary(trials)
    assert summary["reference"] == "factr" and summary["horizon_s"] == HORIZON_S
    assert summary["tasks"]["cup"]["vr"]["rescued"] == next(
        r.rescued for r in rows if (r.task, r.method) == ("cup", "vr")
    )
    assert summary["pooled"]["ours"]["lost"] == pooled["ours"].lost
    table = statistics_table(rows + list(pooled.values()))
    assert table.count("\n| pooled | ") == 2
