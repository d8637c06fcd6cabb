"""teleguide collect: files, summary keys, and independence from the worker count."""

import json

import pytest

from teleguide.data.reader import load_dataset
from teleguide.errors import TeleguideError
from teleguide.sim.collect import CollectConfig, collect


def test_collect_writes_episodes_and_summary(tmp_path):
    summary = collect(CollectConfig("peg_insert", episodes=3, seed=20, out=tmp_path), False)
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk == json.loads(json.dumps(summary))
    for key in ("episodes", "successes", "failures", "causes", "by_skill"):
        assert key in on_disk
    assert on_disk["episodes"] == 3 == on_disk["successes"] + on_disk["failures"]
    assert sum(on_disk["causes"].values()) == on_disk["failures"]
    dataset = load_dataset(tmp_path)
    assert len(dataset.episodes) == 3
    assert len(dataset.episode(0)["timestamp"]) > 10


def test_worker_count_does_not_change_the_result(tmp_path):
    one = collect(CollectConfig("peg_insert", episodes=2, seed=40, out=tmp_path / "a"), False)
    two = collect(
        CollectConfig("peg_insert", episodes=2, seed=40, out=tmp_path / "b", workers=2), False
    )
    assert one == two


def test_a_collection_sets_its_populations_cue_yield_and_keeps_to_it(tmp_path):
    """``--cue-yield`` gives every operator of the collection that yield, recorded with
    each episode; a folder collected with one yield refuses another."""
    collect(CollectConfig("peg_insert", episodes=1, seed=5, out=tmp_path, cue_yield=1.5), False)
    episode = load_dataset(tmp_path).episodes[0]
    assert json.loads(episode["operator"])["cue_yield"] == 1.5
    assert episode["cue_yield"] == 1.5
    with pytest.raises(TeleguideError, match="cue_yield"):
        collect(CollectConfig("peg_insert", episodes=2, seed=5, out=tmp_path), False)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"task": "nope"},
        {"method": "nope"},
        {"operators": "wizards"},
        {"episodes": 0},
        {"cue_yield": -1.0},
        {"cue_yield": float("nan")},
    ],
)
def test_bad_configs_are_rejected(kwargs):
    args = {"task": "peg_insert", **kwargs}
    with pytest.raises(TeleguideError):
        CollectConfig(**args)
