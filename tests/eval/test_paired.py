"""The paired comparison on constructed trials with known answers."""

from __future__ import annotations

import json
import math

import pytest

from teleguide.errors import DatasetError
from teleguide.eval.paired import paired_rows, paired_table, read_trials


def _trial(method, i, success, time_s, g=0.0, seed=None):
    return {
        "seed": 70_000 + i if seed is None else seed,
        "task": "peg",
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
