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
    paired_difference,
    paired_rows,
    paired_summary,
    pooled_rows,
    read_trials,
    restricted_mean_time,
    statistics_table,
)
from teleguide.eval.protocol import EvalConfig, TrialRecord
from teleguide.eval.report import write_report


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
    assert "| peg | ours | 3/4 / 3/4 | 1 / 1 | 0.750 | " in statistics_table([row])
    assert statistics_table([row]).endswith("| -1.00 (2) | 12.0 ± 1.6 / 14.0 ± 4.2 | 0.35 | nan |")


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


def _record(task, method, i, success, time_s):
    return TrialRecord(
        task=task,
        method=method,
        trial=i,
        skill="novice",
        seed=100_000 + i,
        success=success,
        cause="success" if success else "timeout",
        time_s=time_s,
        estop=False,
        mean_g=0.0,
        frac_g_above_0_5=0.0,
        mean_abs_a_minus_a_tele=0.0,
        operator_effort=1.0,
    )


def _records(methods):
    # peg: factr 1/2, ours 2/2 (rescued trial 1), vr 0/2; cup: every method 2/2.
    outcomes = {
        ("peg_insert", "factr"): [(True, 10.0), (False, 60.0)],
        ("peg_insert", "ours"): [(True, 12.0), (True, 20.0)],
        ("peg_insert", "vr"): [(False, 60.0), (False, 60.0)],
        ("cup_handover", "factr"): [(True, 10.0), (True, 14.0)],
        ("cup_handover", "ours"): [(True, 9.0), (True, 14.0)],
        ("cup_handover", "vr"): [(True, 11.0), (True, 15.0)],
    }
    return [
        _record(task, method, i, *outcome)
        for (task, method), trials in outcomes.items()
        if method in methods
        for i, outcome in enumerate(trials)
    ]


def test_the_report_has_the_paired_entry_section_and_table(tmp_path):
    methods = ("factr", "ours", "vr")
    config = EvalConfig(
        tasks=("peg_insert", "cup_handover"), methods=methods, trials=2, out=tmp_path
    )
    data = write_report(config, _records(methods))
    results = json.loads((tmp_path / "results.json").read_text(), parse_constant=_refuse)
    paired = results["paired"]
    assert data["paired"]["pooled"]["ours"]["rescued"] == 1
    assert (paired["reference"], paired["horizon_s"]) == ("factr", 30.0)
    assert set(paired["tasks"]) == {"peg_insert", "cup_handover"}
    assert set(paired["tasks"]["peg_insert"]) == {"ours", "vr"}
    peg_ours = paired["tasks"]["peg_insert"]["ours"]
    assert (peg_ours["rescued"], peg_ours["lost"], peg_ours["mcnemar_p"]) == (1, 0, 0.5)
    assert peg_ours["rmst_s"] == pytest.approx(16.0)
    assert peg_ours["reference_rmst_s"] == pytest.approx(20.0)
    assert peg_ours["paired_time_s"] == pytest.approx(2.0) and peg_ours["paired_trials"] == 1
    peg_vr = paired["tasks"]["peg_insert"]["vr"]
    assert peg_vr["time_mean_s"] is None and peg_vr["paired_time_s"] is None  # NaN: null
    pooled = paired["pooled"]["vr"]
    assert (pooled["trials"], pooled["successes"], pooled["lost"]) == (4, 2, 1)
    assert pooled["mcnemar_p"] == 1.0
    report = (tmp_path / "report.md").read_text()
    assert "## Paired against factr" in report
    assert report.index("## Table I") < report.index("## Paired") < report.index("## Beyond")
    assert "| peg_insert | ours | 1/2 / 2/2 | 1 / 0 | 0.500 | +0.50 [-0.19, +1.00] | 20.0" in report
    assert "| pooled | vr | 3/4 / 2/4 | 0 / 1 | 1.000 |" in report
    table = (tmp_path / "table.md").read_text()
    assert table.index("| factr |") < table.index("**Paired against factr**")
    assert "| pooled | ours | 3/4 / 4/4 | 1 / 0 | 0.500 |" in table


def test_without_the_reference_there_is_no_paired_section(tmp_path):
    methods = ("ours", "vr")
    config = EvalConfig(
        tasks=("peg_insert", "cup_handover"), methods=methods, trials=2, out=tmp_path
    )
    write_report(config, _records(methods))
    assert "paired" not in json.loads((tmp_path / "results.json").read_text())
    assert "Paired" not in (tmp_path / "report.md").read_text()
    assert "Paired" not in (tmp_path / "table.md").read_text()
    alone = EvalConfig(tasks=("peg_insert",), methods=("factr",), trials=2, out=tmp_path)
    data = write_report(alone, _records(("factr",))[:2])
    assert "paired" not in data and "Paired" not in (tmp_path / "report.md").read_text()


def _refuse(constant):
    raise ValueError(f"results.json holds {constant}, which is not JSON")


def test_the_paired_success_difference_and_its_interval():
    assert paired_difference(0, 0, 0) == (pytest.approx(math.nan, nan_ok=True),) * 3
    diff, low, high = paired_difference(12, 4, 80)
    assert diff == pytest.approx(0.1)
    se = math.sqrt(16 - 64 / 80) / 80
    assert (low, high) == (pytest.approx(0.1 - 1.96 * se), pytest.approx(0.1 + 1.96 * se))
    assert paired_difference(0, 0, 40) == (0.0, 0.0, 0.0)  # no discordant pair, no spread
    assert paired_difference(2, 0, 2)[2] == 1.0  # kept inside [-1, 1]
