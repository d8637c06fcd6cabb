"""The guidance sweep: every point paired with one reference run, resumable, one table."""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict

import pytest

from teleguide.errors import ConfigError
from teleguide.eval.protocol import EvalConfig
from teleguide.eval.sweep import SweepConfig, sweep


@pytest.fixture
def models(tiny_model, tmp_path):
    """A models folder as evaluate reads it: MODELS/<task>/ (the tiny peg model)."""
    folder = tmp_path / "models"
    folder.mkdir()
    (folder / "peg_insert").symlink_to(tiny_model)
    return folder


def test_each_point_is_paired_with_one_reference_run_and_a_rerun_runs_nothing(models, tmp_path):
    base = EvalConfig(
        tasks=("peg_insert",), trials=2, models=models, workers=1, time_limit=2.0, seed=70_000
    )
    config = SweepConfig(
        eval=base, laws=("attractor", "correction"), risks=("q", "max"), out=tmp_path / "sw"
    )
    assert list(config.points()) == [
        "attractor_q_K1",
        "attractor_max_K1",
        "correction_q_K1",
        "correction_max_K1",
    ]
    text = sweep(config, progress=False)
    reference = (tmp_path / "sw" / "reference" / "trials.jsonl").read_text().splitlines()
    assert len(reference) == 2 and {json.loads(r)["method"] for r in reference} == {"factr"}
    for name in config.points():
        trials = (tmp_path / "sw" / "points" / name / "trials.jsonl").read_text().splitlines()
        assert [json.loads(t)["method"] for t in trials] == ["ours", "ours"]
        assert f"| peg_insert | {name} | " in text and f"| pooled | {name} | " in text
    summary = json.loads((tmp_path / "sw" / "sweep.json").read_text())
    assert summary["points"] == list(config.points()) and len(summary["rows"]) == 8
    assert (tmp_path / "sw" / "sweep.md").read_text() == text
    sweep(config, progress=False)  # finished: every trial is found, none runs again
    again = (tmp_path / "sw" / "reference" / "trials.jsonl").read_text().splitlines()
    assert again == reference


def test_a_sweep_refuses_an_unknown_law_with_the_choices():
    with pytest.raises(ConfigError, match="anisotropic"):
        SweepConfig(laws=("spring",))  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="K_max"):
        SweepConfig(K_max=(float("nan"),))
    with pytest.raises(ConfigError, match="chunk"):
        SweepConfig(directions=("diffusion",))  # type: ignore[arg-type]


def test_a_chunk_point_is_named_apart_and_the_actor_points_keep_their_names():
    config = SweepConfig(laws=("anisotropic",), directions=("actor", "chunk"))
    points = config.points()
    assert list(points) == ["anisotropic_q_K1", "anisotropic_q_K1_chunk"]
    assert [p.guidance.direction for p in points.values()] == ["actor", "chunk"]
    # The actor's guidance is recorded as before the direction was a choice: its trials
    # resume; the chunk direction's are its own.
    actor, chunk = (p.guidance_id("ours") for p in points.values())
    before = asdict(points["anisotropic_q_K1"].guidance)
    before = {k: v for k, v in before.items() if k not in ("dt_pi", "dt_s", "direction")}
    text = json.dumps(before, sort_keys=True)
    assert actor == hashlib.sha256(text.encode()).hexdigest()[:12] != chunk
