"""Fingerprints of the code and model behind an episode, and resuming only onto the same."""

import json

import pytest

from teleguide.data.reader import load_dataset
from teleguide.errors import DatasetError
from teleguide.eval.protocol import EvalConfig, evaluate
from teleguide.sim import collect as collect_module
from teleguide.sim import provenance
from teleguide.sim.collect import CollectConfig, collect


def test_the_code_fingerprint_follows_the_episode_packages(tmp_path):
    (tmp_path / "sim").mkdir()
    (tmp_path / "eval").mkdir()
    source = tmp_path / "sim" / "operator.py"
    source.write_text("speed = 0.10\n")
    before = provenance.code_fingerprint(tmp_path)
    (tmp_path / "eval" / "report.py").write_text("# not part of an episode\n")
    provenance.code_fingerprint.cache_clear()
    assert provenance.code_fingerprint(tmp_path) == before
    source.write_text("speed = 0.12\n")
    provenance.code_fingerprint.cache_clear()
    changed = provenance.code_fingerprint(tmp_path)
    assert changed != before
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "schema.py").write_text("STATE = 'observation.state'\n")
    provenance.code_fingerprint.cache_clear()
    assert provenance.code_fingerprint(tmp_path) != changed
    assert len(provenance.code_fingerprint()) == 12


def test_the_model_fingerprint_follows_weights_and_calibration(tmp_path):
    for name in provenance.MODEL_FILES:
        (tmp_path / name).write_bytes(b"one")
    before = provenance.model_fingerprint(tmp_path)
    (tmp_path / "calibration.json").write_bytes(b"two")
    assert provenance.model_fingerprint(tmp_path) != before
    assert provenance.model_fingerprint(None) == ""


def test_a_collection_made_by_other_code_is_refused_not_resumed(tmp_path, monkeypatch):
    config = CollectConfig("peg_insert", episodes=1, seed=60, out=tmp_path)
    collect(config, progress=False)
    episode = load_dataset(tmp_path).episodes[0]
    assert episode["code"] == provenance.code_fingerprint() and episode["model"] == ""
    monkeypatch.setattr(collect_module, "code_fingerprint", lambda: "0123456789ab")
    with pytest.raises(DatasetError, match=r"made with code .* collect into a new folder"):
        collect(CollectConfig("peg_insert", episodes=2, seed=60, out=tmp_path), progress=False)
    assert len(load_dataset(tmp_path).episodes) == 1


def test_evaluation_reruns_trials_of_another_seed_or_other_code(tmp_path, monkeypatch):
    def run(seed):
        config = EvalConfig(("peg_insert",), ("factr",), 1, seed=seed, out=tmp_path, workers=1)
        return evaluate(config, progress=False)

    log = tmp_path / "trials.jsonl"
    first = run(300_000)
    assert run(300_000) == first and len(log.read_text().splitlines()) == 1
    moved = run(300_500)
    assert moved[0].seed == 300_500 and len(log.read_text().splitlines()) == 2
    monkeypatch.setattr("teleguide.eval.protocol.code_fingerprint", lambda: "0123456789ab")
    other = run(300_000)
    assert other[0].code == "0123456789ab" and len(log.read_text().splitlines()) == 3
    assert json.loads(log.read_text().splitlines()[0])["code"] == provenance.code_fingerprint()
