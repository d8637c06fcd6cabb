"""``collect --record`` and ``evaluate --record``: the episodes a run makes, as a rerun
recording, each under its own prefix on one timeline, read back with rerun's reader."""

from __future__ import annotations

import shutil
from dataclasses import replace

import numpy as np
import pytest

from teleguide.arms import SIDES
from teleguide.data.reader import load_dataset
from teleguide.eval.protocol import EvalConfig, evaluate

rr = pytest.importorskip("rerun", reason="rerun-sdk (the viz extra) is not installed")
pytest.importorskip("rerun.chunk", reason="this rerun-sdk has no RrdReader")

from tests.viz.test_rerun_log import read_back  # noqa: E402  (needs rerun)


def test_collect_records_every_episode_it_writes(collection, tmp_path):
    from teleguide.sim.collect import collect

    root, rrd = tmp_path / "dataset", tmp_path / "collect.rrd"
    collect(replace(collection, out=root, episodes=2, record=rrd), progress=False)
    dataset = load_dataset(root)
    times = read_back(rrd)
    for index in (0, 1):
        stamps = dataset.episode(index)["timestamp"].astype(np.float64)
        for side in SIDES:
            path = f"/episode_{index}/{side}/follower/joint4"
            assert len(times[path]) == len(stamps), path
            assert max(times[path]) == pytest.approx(stamps[-1] * 1e9, abs=1e3)
        assert f"/episode_{index}/events" in times
    # A resumed run records only what it adds: the third episode, under its own index.
    again = tmp_path / "again.rrd"
    collect(replace(collection, out=root, episodes=3, record=again), progress=False)
    assert {p.split("/")[1] for p in read_back(again)} == {"episode_2"}


def test_evaluate_records_each_trial_with_its_methods_side_by_side(tiny_model, tmp_path):
    models = tmp_path / "models"
    shutil.copytree(tiny_model, models / "peg_insert")
    rrd = tmp_path / "evaluate.rrd"
    config = EvalConfig(
        tasks=("peg_insert",),
        methods=("factr", "ours"),
        trials=1,
        models=models,
        out=tmp_path / "eval",
        workers=1,
        time_limit=3.0,
        record=rrd,
    )
    records = evaluate(config, progress=False)
    times = read_back(rrd)
    for record in records:
        base = f"/peg_insert/trial_000/{record.method}"
        frames = len(times[f"{base}/left/leader/joint1"])
        assert frames == pytest.approx(record.time_s * 25, abs=2)  # 25 Hz policy frames
        assert f"{base}/events" in times
    ours = "/peg_insert/trial_000/ours"
    assert {f"{ours}/assist/q_norm", f"{ours}/assist/g", f"{ours}/left/tau_guide/joint1"} <= set(
        times
    )
    assert not any(p.startswith("/peg_insert/trial_000/factr/assist") for p in times)
