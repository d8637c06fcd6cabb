"""An expert who watches a novice's episode takes the leaders over where a careful step
goes wrong, hands them back once the step is done, and the frames say who acted."""

from __future__ import annotations

import json

import numpy as np
import pytest

from teleguide.data.reader import load_dataset
from teleguide.data.schema import INTERVENTION
from teleguide.errors import ConfigError
from teleguide.sim.collect import CollectConfig, collect
from teleguide.sim.intervention import InterventionConfig
from teleguide.sim.rollout import run_episode

# Novice peg insertions that the watcher takes over (measured: 2-4 takeovers each).
SEED = 5000


@pytest.fixture(scope="module")
def watched():
    """One novice peg episode alone and the same one watched by an expert."""
    alone = run_episode("peg_insert", "factr", "novice", SEED)
    with_expert = run_episode(
        "peg_insert", "factr", "novice", SEED, intervention=InterventionConfig()
    )
    return alone, with_expert


def test_the_expert_takes_over_and_hands_back(watched):
    _, episode = watched
    taken = episode.frames[INTERVENTION]
    assert taken.dtype == bool and len(taken) == len(episode.frames["timestamp"])
    assert episode.takeovers is not None and episode.takeovers >= 1
    # The novice holds the leaders at the start and between takeovers: one stretch of
    # frames per takeover (the last may begin after the last frame).
    assert not taken[0] and 0 < taken.mean() < 0.5
    starts = np.flatnonzero(np.diff(taken.astype(int)) == 1)
    assert len(starts) in (episode.takeovers, episode.takeovers - 1)


def test_nothing_changes_before_the_first_takeover(watched):
    """The watcher looks through streams of its own: until it acts, the episode is the
    novice's alone, frame for frame (the frame before the first taken over holds a
    command that the takeover ended: its mean runs to the next frame)."""
    alone, episode = watched
    first = int(np.argmax(episode.frames[INTERVENTION]))
    assert first > 10
    for key, values in alone.frames.items():
        if key in episode.frames:
            np.testing.assert_array_equal(
                episode.frames[key][: first - 1], values[: first - 1], key
            )
    assert not np.array_equal(episode.frames["action.right_joint.vel"][: first + 5],
                              alone.frames["action.right_joint.vel"][: first + 5])  # fmt: skip


def test_the_same_seed_gives_the_same_intervention(watched):
    _, episode = watched
    again = run_episode("peg_insert", "factr", "novice", SEED, intervention=InterventionConfig())
    np.testing.assert_array_equal(again.frames[INTERVENTION], episode.frames[INTERVENTION])
    np.testing.assert_array_equal(again.frames["action.right_joint.vel"],
                                  episode.frames["action.right_joint.vel"])  # fmt: skip
    assert again.outcome == episode.outcome


def test_only_steps_that_go_down_or_up_are_judged():
    """The cup's side grasp (the right hand's step 1) slides 12 cm across to the cup: its
    offset across is the way still to go, and the watcher leaves it be; what it takes over
    are careful steps that go down, the placing among them."""
    from teleguide.sim.tasks import get_task

    script = get_task("cup_handover").script()
    taken = []
    for seed in (5000, 5001):
        runs = []
        run_episode(
            "cup_handover",
            "factr",
            "novice",
            seed,
            intervention=InterventionConfig(),
            setup=runs.append,
        )
        taken += [(side, index) for _, side, index in runs[0].watcher.log]
    assert taken, "the watcher took nothing over"
    assert ("right", 1) not in taken
    assert all(script[side][index].speed_scale < 1.0 for side, index in taken)


@pytest.mark.parametrize(
    "change", [{"takeover_error": 0.0}, {"approach": -1.0}, {"confirm_s": float("nan")}]
)
def test_the_intervention_settings_are_checked(change):
    with pytest.raises(ConfigError, match=next(iter(change))):
        InterventionConfig(**change)


def test_an_unknown_watcher_is_named():
    with pytest.raises(ConfigError, match="expert"):
        InterventionConfig(watcher="robot")


def test_a_method_without_leaders_has_nothing_to_take_over(tmp_path):
    with pytest.raises(ConfigError, match="no leaders"):
        CollectConfig("peg_insert", method="vr", intervene="expert", out=tmp_path)


def test_a_collection_with_a_watcher_records_who_acted(tmp_path, load_benchmark):
    out = tmp_path / "watched"
    summary = collect(
        CollectConfig(
            "peg_insert", operators="novice", episodes=2, seed=SEED, out=out, intervene="expert"
        ),
        progress=False,
    )
    assert summary["takeovers"]["total"] >= 2
    dataset = load_dataset(out)
    assert dataset.features[INTERVENTION]["dtype"] == "bool"
    frames = dataset.episode(0)
    assert frames[INTERVENTION].any() and not frames[INTERVENTION].all()
    assert dataset.episodes[0]["intervene"] == "expert"
    assert dataset.episodes[0]["takeovers"] >= 1
    json.loads((out / "summary.json").read_text())  # written whole
    table = load_benchmark("intervention_data").describe(out).splitlines()
    assert table[0].startswith("| watched | novice | 2 |")
    assert table[-1].startswith("| watched | all |")
