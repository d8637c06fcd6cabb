"""Cross-validated warning figures: folds that hold every episode out once, the pooled
figures and their bootstrap, and ``teleguide train --folds 2`` end to end."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import lerobot_style
from teleguide.cli import main
from teleguide.data.reader import load_dataset
from teleguide.errors import ConfigError
from teleguide.learn.folds import FIGURES, HeldOutRisks, assign_folds, bootstrap

LENGTHS = [40, 36, 30, 44, 32, 40, 36, 48, 40, 44, 38, 42]


def _foreign(tmp_path, failed=lambda i: i % 3 == 0):
    """A 12-episode LeRobot dataset recorded elsewhere, and its labels file."""
    root = tmp_path / "towel"
    lerobot_style(root, LENGTHS)
    labels = tmp_path / "labels.json"
    entries = {
        str(i): {"success": not failed(i), "failure_frame": None} for i in range(len(LENGTHS))
    }
    labels.write_text(json.dumps({"episodes": entries}))
    return root, labels


@pytest.mark.parametrize("folds", [2, 3, 4])
def test_every_episode_is_held_out_once_and_each_fold_holds_both_outcomes(tmp_path, folds):
    root, labels = _foreign(tmp_path)
    dataset = load_dataset(root, labels=labels)
    held = assign_folds(dataset, folds, seed=0)
    assert len(held) == folds
    flat = sorted(e for fold in held for e in fold)
    assert flat == sorted(dataset.labels)
    for fold in held:
        outcomes = {dataset.labels[e].success for e in fold}
        assert outcomes == {True, False}
        assert abs(len(fold) - len(LENGTHS) / folds) < 1.0 + 1e-9
    assert assign_folds(dataset, folds, seed=0) == held  # seeded
    assert assign_folds(dataset, folds, seed=1) != held


def test_more_folds_than_failures_is_one_error_naming_the_counts(tmp_path):
    root, labels = _foreign(tmp_path, failed=lambda i: i in (0, 5))
    dataset = load_dataset(root, labels=labels)
    with pytest.raises(ConfigError, match="2 failed"):
        assign_folds(dataset, 3, seed=0)


def _held(risks, frames, thresholds):
    n = len(frames)
    return HeldOutRisks(
        episodes=list(range(n)),
        failure_frames=frames,
        risks={
            "chosen": risks,
            "time_alone": [np.arange(len(r)) / 10.0 for r in risks],
            "logistic": risks,
        },
        thresholds={k: np.asarray(thresholds, float) for k in ("chosen", "time_alone", "logistic")},
    )


def test_a_risk_that_separates_the_outcomes_scores_one_with_a_tight_interval():
    # Failures (at frame 30 of 40) sit below the successes' 0.1 for two seconds, then
    # ramp from 0.2 to 1: over every frame the figures read, above the successes.
    fail = np.concatenate([np.full(20, 0.05), np.linspace(0.2, 1.0, 20)])
    risks = [fail.copy() for _ in range(5)] + [np.full(40, 0.1) for _ in range(7)]
    frames = [30] * 5 + [None] * 7
    held = _held(risks, frames, [0.15] * 12)  # above from frame 20: warned 1 s ahead
    observed, draws = bootstrap(held, horizon=10, fps=10.0, draws=200)
    assert draws.shape == (200, len(FIGURES))
    assert observed["time_matched_auroc"] == pytest.approx(1.0)
    assert observed["early_auroc_0_5s"] == pytest.approx(1.0)
    assert observed["time_alone_auroc"] == pytest.approx(0.5)
    assert observed["false_alarm_rate"] == 0.0
    assert observed["lead_time_median_s"] == pytest.approx(1.0)
    assert np.nanmin(draws[:, 0]) == pytest.approx(1.0)
    # A risk that ranks the other way round scores 0, and its difference is negative.
    flipped = _held([1.0 - r for r in risks], frames, [0.5] * 12)
    worse = HeldOutRisks(
        flipped.episodes, frames, {**flipped.risks, "logistic": risks}, flipped.thresholds
    )
    observed, _ = bootstrap(worse, horizon=10, fps=10.0, draws=50)
    assert observed["time_matched_auroc"] == pytest.approx(0.0)
    assert observed["difference_to_logistic"] == pytest.approx(-1.0)


def test_each_episode_keeps_its_own_folds_threshold():
    # Two successes at 0.3: a fold threshold of 0.2 warns the first, 0.5 not the second.
    risks = [np.full(40, 0.9), np.full(40, 0.3), np.full(40, 0.3)]
    held = _held(risks, [30, None, None], [0.5, 0.2, 0.5])
    observed, _ = bootstrap(held, horizon=10, fps=10.0, draws=10)
    assert observed["false_alarm_rate"] == pytest.approx(0.5)


def test_train_with_two_folds_pools_every_episode_and_score_reads_it(
    tmp_path, capsys, load_benchmark
):
    root, labels = _foreign(tmp_path)
    out = tmp_path / "model"
    small = ["--hidden", "32", "--depth", "2", "--batch-size", "64", "--steps", "4"]
    small += ["--save-every", "4", "--n-uniform", "2", "--n-perturbed", "2"]
    main(["train", "--dataset", str(root), "--labels", str(labels), "--out", str(out), *small,
          "--folds", "2"])  # fmt: skip
    said = capsys.readouterr().out
    assert "cross-validated over 12 episodes (4 failed), 2 folds" in said
    metrics = json.loads((out / "metrics.json").read_text())
    block = metrics["cross_validated"]
    assert block["episodes"] == 12 and block["failures"] == 4 and block["folds"] == 2
    for name in FIGURES:
        low, high = block[f"{name}_interval"]
        assert name in block and low <= high
    assert block["training_s"] > 0
    held = [set(json.loads((out / "folds" / k / "config.json").read_text())["dataset"][
        "heldout_episodes"]) for k in ("0", "1")]  # fmt: skip
    assert held[0] | held[1] == set(range(12)) and not held[0] & held[1]
    for k, fold_held in zip(("0", "1"), held, strict=True):
        recorded = json.loads((out / "folds" / k / "config.json").read_text())["dataset"]
        assert not set(recorded["calibration_episodes"]) & fold_held  # fitted on training folds
        assert not set(recorded["train_episodes"]) & fold_held
        assert not (out / "folds" / k / "goal_value.safetensors").exists()  # the warning alone
    # The checkpoint itself is the single split's, as without folds.
    assert json.loads((out / "config.json").read_text())["dataset"]["heldout_episodes"] != [
        sorted(h) for h in held
    ]
    main(["score", str(out)])
    rescored = json.loads((out / "metrics_rescored.json").read_text())["cross_validated"]
    for name in FIGURES:
        assert rescored[name] == pytest.approx(block[name], nan_ok=True)
    assert len(block["fold_time_matched_auroc"]) == 2
    # Another number of folds holds other episodes out: its folds do not resume these.
    with pytest.raises(SystemExit):
        main(["train", "--dataset", str(root), "--labels", str(labels), "--out", str(out),
              *small, "--folds", "3"])  # fmt: skip
    assert "trained with other settings" in capsys.readouterr().err
    table = load_benchmark("warning_table").table([out])
    assert "| model | 12 / 4 | cv: combined, 2 folds |" in table
    # The intervals benchmark reads the folds too, and agrees with the block.
    scope, figures = load_benchmark("warning_intervals").model_intervals(out)
    assert scope == "every episode, folds pooled"
    assert figures["time_matched_auroc"][0] == pytest.approx(block["time_matched_auroc"])


def test_pooled_folds_may_not_hold_an_episode_twice():
    from teleguide.errors import CheckpointError

    one = _held([np.zeros(5)], [None], [0.5])
    with pytest.raises(CheckpointError, match="the same episodes"):
        HeldOutRisks.pooled([one, one])


def test_folds_are_refused_beside_a_skill_split_or_the_validation_split():
    from teleguide.learn.config import LearnConfig

    with pytest.raises(ConfigError, match="heldout_skill"):
        LearnConfig(folds=5, heldout_skill="novice")
    with pytest.raises(ConfigError, match="validation"):
        LearnConfig(folds=5, split="validation")
