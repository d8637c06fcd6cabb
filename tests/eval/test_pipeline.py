"""The pipeline end to end at a tiny scale, the report files, and fair comparison."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from teleguide.data.reader import load_dataset
from teleguide.data.schema import INTERVENTION
from teleguide.errors import ConfigError, UnknownNameError
from teleguide.eval.pipeline import PipelineConfig, run_pipeline
from teleguide.eval.protocol import EvalConfig, evaluate
from teleguide.sim.rollout import run_episode
from teleguide.strict_json import finite_or_none

COMPARED = ("human", "gello", "vr", "factr", "ours")
TASKS = ("peg_insert", "cup_handover")


@pytest.fixture(scope="module")
def demo(tmp_path_factory, tiny_learn):
    out = tmp_path_factory.mktemp("demo")
    learn = tiny_learn(steps=10, save_every=10)
    config = PipelineConfig(
        tasks=TASKS, episodes=3, trials=2, methods=COMPARED, learn=learn, out=out, workers=1
    )
    return out, run_pipeline(config, progress=False)


def test_every_output_exists_and_parses(demo):
    out, data = demo
    assert INTERVENTION in load_dataset(out / "data" / TASKS[0]).features  # watched
    ev = out / "evaluate"
    results = _strict_json((ev / "results.json").read_text())
    assert results == finite_or_none(data)  # NaN in memory is null on disk
    for line in (ev / "trials.jsonl").read_text().splitlines():
        _strict_json(line)
    for task in TASKS:
        for method in COMPARED:
            entry = results["results"][task][method]
            for key in (
                "trials",
                "successes",
                "success_rate",
                "time_mean_s",
                "time_std_s",
                "estops",
                "causes",
                "mean_g",
                "mean_g_final",
                "frac_g_above_0_5",
                "mean_abs_a_minus_a_tele",
                "operator_effort",
                "frac_tau_at_max",
                "attempts_mean",
            ):
                assert key in entry, key
            assert entry["trials"] == 2
            assert entry["attempts_mean"] >= 1.0
    assert len(results["trials"]) == len(TASKS) * len(COMPARED) * 2
    table_i, paired = (ev / "table.md").read_text().split("**Paired against factr**")
    blocks = table_i.strip().split("\n\n")
    tables = [b.splitlines() for b in blocks if b.startswith("|")]
    assert len(tables) == 2  # cup_handover in the paper's Group 2, peg_insert not the paper's
    for table in tables:
        assert [row.split("|")[1].strip() for row in table[2:]] == list(COMPARED)
    # After Table I, the paired table: each task's other methods against factr, then pooled.
    others = [m for m in COMPARED if m != "factr"]
    cells = [row.split("|")[1:3] for row in paired.strip().splitlines()[2:]]
    assert [(t.strip(), m.strip()) for t, m in cells] == [
        (task, method) for task in (*TASKS, "pooled") for method in others
    ]
    assert set(results["paired"]["pooled"]) == set(others)
    rows = list(csv.reader((ev / "table.csv").read_text().splitlines()))
    assert [r[0] for r in rows[1:]] == list(COMPARED)
    tex = (ev / "table.tex").read_text()
    assert tex.startswith(r"\begin{tabular}") and tex.count(r"\\") == len(COMPARED) + 3
    for png in ("completion_time.png", "success_rate.png"):
        assert (ev / png).read_bytes()[:4] == b"\x89PNG"
    report = (ev / "report.md").read_text()
    assert "Table I" in report and "AUROC" in report and "## Paired against factr" in report
    peg = results["results"]["peg_insert"]
    assert peg["ours"]["mean_abs_a_minus_a_tele"] > 0.0  # the assisted path ran its actor
    assert peg["factr"]["mean_abs_a_minus_a_tele"] == 0.0 and peg["factr"]["mean_g"] == 0.0
    for r in results["trials"]:  # the intensity over the last second: within [0, 1], or 0
        assert 0.0 <= r["mean_g_final"] <= 1.0 and (r["method"] == "ours" or not r["mean_g_final"])
    assert results["results"]["peg_insert"]["vr"]["operator_effort"] is None  # nothing held
    assert results["results"]["peg_insert"]["factr"]["operator_effort"] > 0


def test_evaluation_resumes_without_rerunning(demo):
    out, _ = demo
    config = EvalConfig(
        tasks=TASKS,
        methods=COMPARED,
        trials=2,
        models=out / "models",
        out=out / "evaluate",
        workers=1,
    )
    log = out / "evaluate" / "trials.jsonl"
    before = log.read_text()
    again = evaluate(config, progress=False)
    assert log.read_text() == before and len(again) == len(TASKS) * len(COMPARED) * 2


def test_same_trial_index_same_operator_and_start_for_every_method(demo):
    out, data = demo
    by_trial: dict[tuple[str, int], set] = {}
    for r in data["trials"]:
        by_trial.setdefault((r["task"], r["trial"]), set()).add((r["seed"], r["skill"]))
    assert all(len(v) == 1 for v in by_trial.values())
    ((seed, skill),) = by_trial[("peg_insert", 1)]
    episodes = [
        run_episode("peg_insert", m, skill, seed, model=out / "models" / "peg_insert")
        for m in ("factr", "ours", "vr")
    ]
    first = [e.frames["environment_state"][0] for e in episodes]
    for other in first[1:]:
        np.testing.assert_array_equal(first[0], other)
    assert episodes[0].operator == episodes[1].operator == episodes[2].operator


def test_assisted_methods_need_models(tmp_path):
    config = EvalConfig(tasks=TASKS, methods=("factr", "ours"), trials=2, out=tmp_path / "ev")
    with pytest.raises(ConfigError, match="needs --models"):
        evaluate(config, progress=False)
    assert not (tmp_path / "ev").exists()  # refused before anything was written
    with pytest.raises(UnknownNameError, match="unknown task 'laundry'; expected one of"):
        EvalConfig(tasks=("laundry",), methods=("factr",))
    with pytest.raises(ConfigError, match="time_limit must be finite and > 0"):
        EvalConfig(tasks=TASKS, methods=("factr",), time_limit=0.0)


def test_trials_run_to_the_protocols_time_limit(demo):
    _, data = demo
    assert {r["time_limit"] for r in data["trials"]} == {EvalConfig().time_limit}
    assert all(r["time_s"] <= EvalConfig().time_limit + 0.5 for r in data["trials"])


def _strict_json(text: str):
    """JSON as a strict parser reads it: NaN and Infinity are not JSON."""

    def refuse(constant: str):
        raise ValueError(f"not JSON: {constant}")

    return json.loads(text, parse_constant=refuse)
