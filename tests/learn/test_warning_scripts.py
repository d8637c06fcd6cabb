"""The warning's benchmark scripts: ``warning_retries.py`` and ``warning_causes.py``
re-score a model's held-out episodes with its own risk file and agree with its metrics;
``warning_intervals.py``'s bootstrap gives known answers on constructed episodes."""

from __future__ import annotations

import json
import sys

import pytest


def test_the_split_false_alarms_add_up_to_the_models_own(load_benchmark, tiny_model):
    parts = load_benchmark("warning_retries").breakdown(tiny_model)
    warned = sum(w for w, _ in parts.values())
    successes = sum(n for _, n in parts.values())
    metrics = json.loads((tiny_model / "metrics.json").read_text())
    assert successes == metrics["heldout_episodes"] - metrics["heldout_failures"] >= 1
    assert warned / successes == metrics["false_alarm_rate"]


def test_the_leads_by_cause_count_every_held_out_episode(load_benchmark, tiny_model):
    leads, alarms = load_benchmark("warning_causes").by_cause(tiny_model)
    metrics = json.loads((tiny_model / "metrics.json").read_text())
    assert sum(len(v) for v in leads.values()) == metrics["heldout_failures"]
    assert len(alarms) == metrics["heldout_episodes"] - metrics["heldout_failures"]
    if alarms:
        assert sum(alarms) / len(alarms) == metrics["false_alarm_rate"]


def _held(risks, threshold, reference, frames):
    import numpy as np

    from teleguide.learn.folds import HeldOutRisks

    n = len(frames)
    return HeldOutRisks(
        list(range(n)),
        frames,
        {"chosen": risks, "time_alone": reference, "logistic": reference},
        {k: np.full(n, threshold) for k in ("chosen", "time_alone", "logistic")},
    )


def test_the_bootstrap_of_a_perfect_warning_meets_every_target_in_every_draw(load_benchmark):
    """Failures whose risk rises 2 s before their failure frame, successes that stay low,
    a reference that is time alone: AUROC 1 against 0.5, a 2 s lead and no false alarm,
    in every draw."""
    import numpy as np

    fps, n = 25.0, 200
    ramp = np.arange(n) / fps
    failed = [np.where(np.arange(n) >= f - 50, 1.0, 0.0) for f in (150, 170, 190)]
    successes = [np.zeros(n) for _ in range(5)]
    frames = [150, 170, 190] + [None] * 5
    reference = [ramp.copy() for _ in frames]
    held = _held(failed + successes, 0.5, reference, frames)
    out = load_benchmark("warning_intervals").intervals(held, horizon=25, fps=fps)
    assert out["time_matched_auroc"] == (1.0, 1.0, 1.0)
    assert out["logistic_auroc"] == (0.5, 0.5, 0.5)
    assert out["lead_time_median_s"][0] == 2.0 and out["false_alarm_rate"] == (0.0, 0.0, 0.0)
    assert out["meets_all"][0] == 1.0


def test_the_failure_geometry_reads_the_object_features_before_the_failure(
    load_benchmark, collected, capsys, monkeypatch
):
    """The collected peg episodes (seed 1 knocks the peg over): the knocked peg has moved
    from its start at its failure frame; the table has a row per group."""
    from teleguide.data.reader import load_dataset

    dataset = load_dataset(collected)
    causes = {e["cause"] for e in dataset.episodes if e["outcome"] == "failure"}
    assert "peg_knocked_over" in causes
    args = ["x", str(collected), "--cause", "peg_knocked_over", "--drift", "peg"]
    monkeypatch.setattr(sys, "argv", [*args, "--tolerance", "0.001"])
    load_benchmark("failure_geometry").main()
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| ")]
    knocked = next(r for r in rows if r.startswith("| peg_knocked_over |"))
    at_failure = knocked.split("|")[3]  # "median cm, beyond" at the failure frame
    assert float(at_failure.split(",")[1]) == 1.0  # the knocked peg is off its start


def test_the_wilson_interval_of_a_share(load_benchmark):
    wilson = load_benchmark("warning_causes").wilson
    assert wilson(0, 10)[0] == 0.0 and 0.25 < wilson(0, 10)[1] < 0.35  # not [0, 0]
    low, high = wilson(5, 10)
    assert low == pytest.approx(1 - high) and 0.2 < low < 0.25
    assert wilson(10, 10)[1] == pytest.approx(1.0)


def test_the_bootstrap_refuses_a_split_without_both_outcomes(load_benchmark):
    import numpy as np
    import pytest

    risks = [np.zeros(50) for _ in range(3)]
    with pytest.raises(ValueError, match="needs failed and successful episodes"):
        load_benchmark("warning_intervals").intervals(
            _held(risks, 0.5, risks, [None] * 3), horizon=25, fps=25.0
        )


def test_the_rise_benchmark_reads_the_frame_period_ending_at_a_time(load_benchmark):
    import numpy as np

    peak = load_benchmark("estop_rise")._window_peak
    times = np.arange(0, 0.2, 0.002)
    ratios = np.where(times > 0.1, 0.9, 0.1)
    assert peak(times, ratios, 0.1) == 0.1  # the 40 ms up to 0.1 s, the spike after it
    assert peak(times, ratios, 0.12) == 0.9


def test_the_rise_benchmark_reruns_a_collections_own_episodes(load_benchmark, collected):
    """With a dataset, the episodes timed are its own: the e-stops of the cause (none
    here) and its first successes, with their recorded seeds and operators."""
    from teleguide.data.reader import load_dataset

    jobs = load_benchmark("estop_rise")._jobs("peg_insert", "estop_torque", 1, 0, collected)
    successes = [e for e in load_dataset(collected).episodes if e["outcome"] == "success"]
    assert jobs == [("peg_insert", "intermediate", int(successes[0]["seed"]), "estop_torque")]
    with pytest.raises(SystemExit, match="not a collection of cup_handover"):
        load_benchmark("estop_rise")._jobs("cup_handover", "estop_torque", 1, 0, collected)


def test_the_leads_by_cause_read_a_reference_on_the_same_episodes(load_benchmark, tiny_model):
    causes = load_benchmark("warning_causes")
    chosen, alarms = causes.by_cause(tiny_model)
    timed, timed_alarms = causes.by_cause(tiny_model, "time_alone")
    assert {k: len(v) for k, v in timed.items()} == {k: len(v) for k, v in chosen.items()}
    assert len(timed_alarms) == len(alarms)


def test_the_misses_summary_tells_a_warned_final_miss_from_a_quiet_retried_one(load_benchmark):
    """One episode: a retried miss at 2 s under a quiet risk, then the final one at 6 s
    with the risk above its threshold from 4.4 s: the final is warned 1.6 s ahead, the
    retried not, the final peaks above the same episode's first."""
    import numpy as np

    script = load_benchmark("retry_misses")
    fps = 25.0
    risk = np.where(np.arange(200) >= 110, 0.8, 0.1)  # frame 110: 4.4 s
    held = {"fps": fps, "risks": {7: (risk, 0.4)}, "episodes": {7: {"outcome": "failure"}}}
    misses = [script.Miss(7, "right", 2.0, False), script.Miss(7, "right", 6.0, True)]
    m = script.summarise(misses, held)
    assert m["leads"] == {True: [pytest.approx(1.6)], False: [0.0]}
    assert m["warned"] == {True: 1, False: 0}
    assert m["peaks"] == {True: [2.0], False: [0.25]}  # over the threshold 0.4
    assert m["auroc"] == 1.0 and m["paired"] == (1, 1) and m["succeeded"] == 0


def test_a_replay_notes_every_miss_the_episode_counted(load_benchmark):
    """A pen episode whose novice misses the cap twice and gives up (seed 1039 of the
    mixed operators): the re-run notes one retried miss and the final one, as many as its
    attempts, the final at the episode's end."""
    _, cause, frames, misses = load_benchmark("retry_misses")._replay(
        ("pen_uncap", "mixed", 1039, 0)
    )
    assert cause == "cap_not_removed"
    assert [(side, final) for side, _, final in misses] == [("right", False), ("right", True)]
    assert misses[0][1] < misses[1][1] == pytest.approx((frames - 1) / 25.0, abs=0.05)
