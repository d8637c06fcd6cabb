"""teleguide train end to end on a tiny dataset: outputs, determinism, resuming."""

from __future__ import annotations

import csv
import json
import math
from dataclasses import replace

import pytest
import torch
from safetensors.torch import load_file

from teleguide.errors import CheckpointError, ConfigError, DatasetError
from teleguide.learn.cql import CQL
from teleguide.learn.risk import Risk
from teleguide.learn.train import train


@pytest.fixture(scope="module")
def tiny(tiny_learn):
    return tiny_learn(steps=20, log_every=5, save_every=10)


def _weights(path):
    return load_file(str(path / "model.safetensors"))


def test_outputs_and_determinism(collected, tmp_path, tiny):
    metrics = train(collected, tmp_path / "a", tiny, progress=False)
    out = tmp_path / "a"
    for name in (
        "model.safetensors",
        "config.json",
        "calibration.json",
        "metrics.json",
        "losses.csv",
        "scores.png",
        "risk.json",
    ):
        assert (out / name).exists(), name
    on_disk = json.loads((out / "metrics.json").read_text())
    scored = ("time_matched_auroc", "early_auroc_0_5s", "early_auroc_1s")
    for key in (
        "auroc_q",
        "auroc_aux",
        "risk",
        *scored,
        "lead_time_median_s",
        "false_alarm_rate",
        "heldout_episodes",
    ):
        assert key in on_disk
    assert on_disk["risk"] == "combined"
    assert set(on_disk["risks"]) == {
        f"{r}{u}" for r in ("q", "aux", "combined", "either") for u in ("", "_uncertain")
    }
    for entry in (*on_disk["risks"].values(), *on_disk["references"].values()):
        assert {*scored, "lead_time_median_s", "false_alarm_rate", "threshold"} <= set(entry)
    assert Risk.from_dict(json.loads((out / "risk.json").read_text())).name == "combined"
    assert on_disk["heldout_episodes"] == metrics["heldout_episodes"] >= 1
    rows = list(csv.DictReader((out / "losses.csv").read_text().splitlines()))
    assert [int(r["step"]) for r in rows] == [5, 10, 15, 20]
    assert all(math.isfinite(float(r["critic_total"])) for r in rows)
    info = json.loads((out / "config.json").read_text())
    assert info["learn"]["steps"] == 20 and len(info["dataset"]["fingerprint"]) == 16

    train(collected, tmp_path / "b", tiny, progress=False)
    a, b = _weights(out), _weights(tmp_path / "b")
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_resume_continues_exactly(collected, tmp_path, tiny, monkeypatch):
    train(collected, tmp_path / "full", tiny, progress=False)
    train(collected, tmp_path / "resumed", replace(tiny, steps=10), progress=False)
    updates = []
    update = CQL.update
    monkeypatch.setattr(CQL, "update", lambda self, *a: updates.append(1) or update(self, *a))
    train(collected, tmp_path / "resumed", tiny, progress=False)
    assert len(updates) == 10  # the second half only: training went on from step 10
    a, b = _weights(tmp_path / "full"), _weights(tmp_path / "resumed")
    assert all(torch.equal(a[k], b[k]) for k in a)
    log = (tmp_path / "resumed" / "losses.csv").read_text().splitlines()
    steps = [int(r["step"]) for r in csv.DictReader(log)]
    assert steps == [5, 10, 15, 20]


@pytest.mark.parametrize("change", [{"hidden": 16}, {"lambda_anchor": 0.9}])
def test_resume_refuses_a_state_trained_with_other_settings(collected, tmp_path, tiny, change):
    """Resuming into an out directory written with other settings is a clear error
    that names them, and leaves what is there untouched."""
    out = tmp_path / "run"
    train(collected, out, replace(tiny, steps=10), progress=False)
    before = _weights(out)
    other = replace(tiny, **change)
    with pytest.raises(CheckpointError, match=f"cannot resume: {next(iter(change))}"):
        train(collected, out, other, progress=False)
    after = _weights(out)
    assert all(torch.equal(before[k], after[k]) for k in before)


def test_resume_refuses_other_network_shapes_without_recorded_settings(collected, tmp_path, tiny):
    """A state saved before settings were recorded is still checked by its shapes."""
    out = tmp_path / "run"
    train(collected, out, replace(tiny, steps=10), progress=False)
    state = out / "train_state" / "state.json"
    meta = json.loads(state.read_text())
    del meta["settings"]
    state.write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match=r"has shape .*other settings"):
        train(collected, out, replace(tiny, hidden=tiny.hidden * 2), progress=False)


def test_cli_train_prints_the_metrics(collected, tmp_path, monkeypatch, capsys):
    from teleguide.cli import main

    argv = [
        "teleguide",
        "train",
        "--dataset",
        str(collected),
        "--out",
        str(tmp_path / "m"),
        "--steps",
        "4",
        "--hidden",
        "16",
        "--depth",
        "1",
        "--batch-size",
        "32",
        "--n-uniform",
        "1",
        "--n-perturbed",
        "1",
        "--heldout-fraction",
        "0.34",
        "--near-value-steps",
        "10",
    ]
    monkeypatch.setattr("sys.argv", argv)
    main()
    printed = json.loads(capsys.readouterr().out)
    assert set(printed) == {
        "auroc_q",
        "auroc_aux",
        "risk",
        "time_matched_auroc",
        "early_auroc_0_5s",
        "early_auroc_1s",
        "lead_time_median_s",
        "false_alarm_rate",
        "heldout_episodes",
    }
    assert (tmp_path / "m" / "model.safetensors").exists()


def test_losses_go_to_tensorboard_when_installed(collected, tmp_path, tiny):
    pytest.importorskip("tensorboard")
    train(collected, tmp_path / "tb", tiny, progress=False)
    assert list((tmp_path / "tb" / "tensorboard").glob("events.out.tfevents.*"))


def test_a_skill_can_be_held_out_and_an_absent_one_is_refused(collected, tmp_path, tiny_learn):
    from types import SimpleNamespace

    from teleguide.learn.train import split_by_skill

    skills = ["expert", "novice", "intermediate", "novice", "expert", "novice"]
    episodes = [{"episode_index": i, "skill": k} for i, k in enumerate(skills)]
    dataset = SimpleNamespace(root=tmp_path, episodes=episodes)
    assert split_by_skill(dataset, "novice") == ([0, 2, 4], [1, 3, 5])
    with pytest.raises(ConfigError, match=r"heldout_skill 'wizard' leaves no .* \(its skills: "):
        train(collected, tmp_path / "m", tiny_learn(heldout_skill="wizard"), progress=False)


@pytest.mark.parametrize("calibration_fraction", [0.0, 0.2, 0.5])
def test_the_splits_are_disjoint_and_validation_leaves_the_held_out_episodes_alone(
    tmp_path, tiny_learn, calibration_fraction
):
    from types import SimpleNamespace

    from teleguide.learn.train import split_for

    outcomes = [i % 3 != 0 for i in range(40)]  # 26 successes, 14 failures
    labels = {i: SimpleNamespace(success=ok) for i, ok in enumerate(outcomes)}
    dataset = SimpleNamespace(root=tmp_path, labels=labels, episodes=[])
    every = set(labels)
    config = tiny_learn(heldout_fraction=0.2, calibration_fraction=calibration_fraction)
    critic, calibration, held = split_for(dataset, config)
    assert set(critic) | set(calibration) | set(held) == every
    assert not (set(critic) & set(calibration) or set(critic) & set(held))
    assert not set(calibration) & set(held)
    assert (len(calibration) > 0) == (calibration_fraction > 0)
    for ids in (calibration, held) if calibration else (held,):  # both outcomes in each
        assert {outcomes[i] for i in ids} == {True, False}

    v_critic, v_calibration, v_scored = split_for(dataset, replace(config, split="validation"))
    assert not (set(v_critic) | set(v_calibration) | set(v_scored)) & set(held)
    assert set(v_critic) | set(v_calibration) | set(v_scored) == every - set(held)
    assert {outcomes[i] for i in v_scored} == {True, False}


def test_a_model_with_a_failure_ensemble_trains_scores_and_loads(collected, tmp_path, tiny):
    from teleguide.learn.checkpoint import load

    out = tmp_path / "ens"
    metrics = train(collected, out, replace(tiny, ensemble=3), progress=False)
    assert metrics["risk"] == "combined_ensemble"
    assert {
        "aux_ensemble",
        "combined_ensemble",
        "combined_ensemble_uncertain",
        "either_ensemble",
        "either_ensemble_uncertain",
    } <= set(metrics["risks"])
    risk = Risk.from_dict(json.loads((out / "risk.json").read_text()))
    assert (risk.name, risk.failure) == ("combined", "ensemble")
    rows = list(csv.DictReader((out / "losses.csv").read_text().splitlines()))
    assert all(float(r["critic_ensemble_fail"]) > 0 for r in rows)
    model, _, _ = load(out)
    assert model.critic.ensemble is not None and model.critic.ensemble.members == 3
    plain = train(collected, tmp_path / "plain", tiny, progress=False)
    assert plain["risk"] == "combined" and "aux_ensemble" not in plain["risks"]


def test_an_advantage_weighted_actor_trains_resumes_and_loads(collected, tmp_path, tiny):
    from teleguide.learn.checkpoint import load
    from teleguide.learn.export import NumpyModel

    awr = replace(tiny, actor_objective="awr")
    train(collected, tmp_path / "full", awr, progress=False)
    rows = list(csv.DictReader((tmp_path / "full" / "losses.csv").read_text().splitlines()))
    assert all(float(r["critic_value"]) > 0 for r in rows)
    model, _, _ = load(tmp_path / "full")
    assert model.critic.value is not None
    NumpyModel.load(tmp_path / "full")  # the real-time model needs no V: it loads
    train(collected, tmp_path / "resumed", replace(awr, steps=10), progress=False)
    train(collected, tmp_path / "resumed", awr, progress=False)
    a, b = _weights(tmp_path / "full"), _weights(tmp_path / "resumed")
    assert any(k.startswith("critic.value.") for k in a)
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_cli_train_fits_the_look_ahead_model_when_asked(collected, tmp_path, monkeypatch, capsys):
    from teleguide.cli import main

    out = tmp_path / "m"
    argv = ["teleguide", "train", "--dataset", str(collected), "--out", str(out)]
    argv += ["--steps", "4", "--hidden", "16", "--depth", "1", "--batch-size", "32"]
    argv += ["--n-uniform", "1", "--n-perturbed", "1", "--heldout-fraction", "0.34"]
    argv += ["--chunk-frames", "0", "--goal-value-steps", "10", "--near-value-steps", "10"]
    argv += ["--dynamics-steps", "5"]
    monkeypatch.setattr("sys.argv", argv)
    main()
    assert "look-ahead model:" in capsys.readouterr().out.splitlines()[-1]
    assert (out / "dynamics.safetensors").is_file() and (out / "dynamics.json").is_file()


def _bare_copy(collected, root, keep):
    """The collected dataset rewritten with only ``keep`` of its features (and the
    labels, the index columns and the outcomes), as a LeRobot dataset from elsewhere."""
    from teleguide.data.reader import load_dataset
    from teleguide.data.schema import INDEX_FEATURES
    from teleguide.data.writer import DatasetWriter

    source = load_dataset(collected)
    kept = {k: f for k, f in source.features.items() if k in keep or k.startswith("next.")}
    kept |= {k: source.features[k] for k in INDEX_FEATURES}
    writer = DatasetWriter(root, source.fps, kept)
    for row in source.episodes:
        frames = source.episode(int(row["episode_index"]))
        columns = {k: frames[k] for k in kept if k not in INDEX_FEATURES[1:]}
        record = {k: row[k] for k in ("outcome", "cause", "failure_frame", "skill", "seed")}
        writer.add_episode(columns, "bimanual teleoperation", record)
    return root


def test_a_dataset_with_only_state_and_action_trains_with_the_defaults(
    collected, tmp_path, tiny, capsys
):
    """Recorded elsewhere: no object poses, no contact torques. The default observation
    is what the dataset has, and it says so; a key named that it lacks stays an error."""
    from teleguide.data.schema import ACTION, CONTACT, STATE

    root = _bare_copy(collected, tmp_path / "bare", {STATE, ACTION})
    train(root, tmp_path / "model", tiny, progress=True)
    assert "observing observation.state (the dataset has no" in capsys.readouterr().out
    saved = json.loads((tmp_path / "model" / "config.json").read_text())
    assert saved["dataset"]["observation_keys"] == [STATE]
    with pytest.raises(DatasetError, match=r"no feature .*observation\.contact_torque"):
        train(root, tmp_path / "named", replace(tiny, observation_keys=(STATE, CONTACT)))
