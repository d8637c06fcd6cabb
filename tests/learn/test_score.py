"""``teleguide score``: a trained warning scored again, on its own held-out episodes (the
figures of training, exactly) or on every episode of another dataset; a training set that
changed is refused."""

from __future__ import annotations

import json
import shutil

import pytest

from teleguide.cli import main
from teleguide.errors import CheckpointError
from teleguide.learn.score import score
from teleguide.strict_json import dumps


def close(a, b, rel: float = 1e-6) -> bool:
    """Nested dicts of numbers (or None) equal to ``rel``."""
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(close(a[k], b[k], rel) for k in a)
    if a is None or b is None:
        return a is b
    return a == pytest.approx(b, rel=rel, abs=1e-12)


def test_on_its_own_held_out_episodes_it_gives_trainings_figures(tiny_model):
    trained = json.loads((tiny_model / "metrics.json").read_text())
    metrics, risk = score(tiny_model)
    again = json.loads(dumps(metrics))  # as metrics.json holds it: NaN as null
    assert risk.name == trained["risk"] == "combined"
    assert again["heldout_episodes"] == trained["heldout_episodes"]
    # The same numbers, to float noise: torch's sums may run on another thread count here.
    assert close(again["risks"], trained["risks"])
    assert close(again["references"], trained["references"])
    assert {"either", "either_uncertain"} <= set(again["risks"])


def test_another_dataset_is_scored_whole_with_the_risk_asked_for(tiny_model, collected):
    metrics, risk = score(tiny_model, collected, risk="either", false_alarm_target=0.2)
    assert metrics["heldout_episodes"] == 3  # every episode of the collection
    assert metrics["risk"] == risk.name == "either"
    assert metrics["time_matched_auroc"] == metrics["risks"]["either"]["time_matched_auroc"]


def test_a_training_set_that_changed_is_refused(tiny_model, tmp_path):
    copy = tmp_path / "model"
    shutil.copytree(tiny_model, copy)
    info = json.loads((copy / "config.json").read_text())
    info["dataset"]["fingerprint"] = "0" * 16
    (copy / "config.json").write_text(json.dumps(info))
    with pytest.raises(CheckpointError, match="not what it was trained on"):
        score(copy)


def test_the_cli_writes_strict_json(tiny_model, collected, tmp_path, capsys):
    out = tmp_path / "m.json"
    main(["score", str(tiny_model), "--dataset", str(collected), "--out", str(out)])
    text = out.read_text()
    assert "NaN" not in text and json.loads(text)["heldout_episodes"] == 3
    assert f"wrote {out}" in capsys.readouterr().out


def test_a_checkpoint_without_its_warning_is_refused_by_file(tiny_model, tmp_path):
    """The loader of the warning scripts reads the checkpoint's own risk; without its
    ``risk.json`` the error names the file."""
    from teleguide.learn.score import load_trained

    copy = tmp_path / "model"
    shutil.copytree(tiny_model, copy)
    trained = load_trained(copy)
    risk, raw = trained.configured_risk()
    assert raw.shape == (len(trained.held),)
    assert risk.threshold == json.loads((copy / "risk.json").read_text())["threshold"]
    (copy / "risk.json").unlink()
    with pytest.raises(CheckpointError, match=r"model/risk.json"):
        trained.configured_risk()


def test_a_checkpoint_from_before_the_fingerprint_loads_and_one_without_its_split_is_refused(
    tiny_model, tmp_path
):
    from teleguide.learn.score import load_trained

    copy = tmp_path / "model"
    shutil.copytree(tiny_model, copy)
    config = json.loads((copy / "config.json").read_text())
    del config["dataset"]["fingerprint"]
    (copy / "config.json").write_text(json.dumps(config))
    assert len(load_trained(copy).held) > 0
    del config["dataset"]["train_episodes"]
    (copy / "config.json").write_text(json.dumps(config))
    with pytest.raises(
        CheckpointError, match=r"does not record the dataset's \['train_episodes'\]"
    ):
        load_trained(copy)
