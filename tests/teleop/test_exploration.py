"""Exploration torque for data collection: its statistics, its bounds, and its place in an
episode and a collection."""

import numpy as np
import pytest

from teleguide.arms import SIDES
from teleguide.data.reader import load_dataset
from teleguide.errors import ConfigError, DatasetError
from teleguide.sim.collect import CollectConfig, collect
from teleguide.sim.rollout import episode_rngs, run_episode
from teleguide.teleop.methods import ExplorationConfig, Exploring, TeleopMethod


class _Constant(TeleopMethod):
    """A base method with a known torque and a visible command adjustment."""

    name = "constant"

    def leader_torque(self, leader, follower, out) -> None:
        for side in SIDES:
            out[f"{side}_joint.effort"][:] = 0.25

    def adjust_command(self, command) -> None:
        command["adjusted"] = True


def _run(config: ExplorationConfig, ticks: int, seed: int = 0) -> np.ndarray:
    method = Exploring(_Constant(), config, np.random.default_rng(seed))
    out = {f"{s}_joint.effort": np.zeros(7) for s in SIDES}
    torques = np.empty((ticks, len(SIDES), 7))
    for k in range(ticks):
        method.leader_torque({}, {}, out)
        torques[k] = [out[f"{s}_joint.effort"] - 0.25 for s in SIDES]
    return torques


@pytest.mark.parametrize("std, cutoff_hz", [(0.1, 1.0), (0.05, 0.5)])
def test_exploration_torque_has_the_stated_spread_and_starts_small(std, cutoff_hz):
    config = ExplorationConfig(std=std, cutoff_hz=cutoff_hz)
    torques = _run(config, 60_000)  # 120 s at the servo rate
    assert np.abs(torques[0]).max() < 0.5 * std  # no jump to full spread when it starts
    settled = torques[5_000:]
    assert np.std(settled) == pytest.approx(std, rel=0.15)
    assert np.abs(settled.mean()) < 0.2 * std
    # Low-passed: one tick barely changes it, unlike white noise of the same spread.
    assert np.std(np.diff(settled, axis=0)) < 0.2 * std
    assert np.abs(torques).max() <= config.limit * std + 1e-12


def test_exploration_torque_follows_its_seed_and_keeps_the_base_method():
    config = ExplorationConfig(std=0.1)
    np.testing.assert_array_equal(_run(config, 200, seed=3), _run(config, 200, seed=3))
    assert not np.array_equal(_run(config, 200, seed=3), _run(config, 200, seed=4))
    method = Exploring(_Constant(), config, np.random.default_rng(0))
    command: dict = {}
    method.adjust_command(command)
    assert command == {"adjusted": True} and method.name == "constant"


@pytest.mark.parametrize("kwargs", [{"std": -0.1}, {"cutoff_hz": 0.0}, {"limit": 0.0}])
def test_bad_exploration_settings_are_rejected(kwargs):
    with pytest.raises(ConfigError):
        ExplorationConfig(**kwargs)


def test_an_explored_episode_differs_records_its_torque_and_keeps_the_operator():
    plain = run_episode("peg_insert", "factr", "intermediate", 7)
    pushed = run_episode(
        "peg_insert", "factr", "intermediate", 7, exploration=ExplorationConfig(std=0.1)
    )
    assert plain.operator == pushed.operator  # the same hand, the same scene
    assert plain.summary()["exploration_std"] == plain.summary()["exploration_hz"] == 0.0
    assert (pushed.summary()["exploration_std"], pushed.summary()["exploration_hz"]) == (0.1, 1.0)
    n = min(len(plain.frames["timestamp"]), len(pushed.frames["timestamp"]))
    key = "leader_torque.left_joint.effort"
    assert not np.allclose(plain.frames[key][:n], pushed.frames[key][:n])
    with pytest.raises(ConfigError, match="no leader"):
        run_episode("peg_insert", "vr", "intermediate", 7, exploration=ExplorationConfig(0.1))


def test_a_collection_keeps_one_exploration_level(tmp_path):
    collect(CollectConfig("peg_insert", episodes=1, seed=20, out=tmp_path, explore_std=0.1), False)
    with pytest.raises(DatasetError, match="exploration_std"):
        collect(CollectConfig("peg_insert", episodes=2, seed=20, out=tmp_path), False)
    with pytest.raises(DatasetError, match="exploration_hz"):
        again = CollectConfig(
            "peg_insert", episodes=2, seed=20, out=tmp_path, explore_std=0.1, explore_hz=5.0
        )
        collect(again, False)
    same = CollectConfig("peg_insert", episodes=2, seed=20, out=tmp_path, explore_std=0.1)
    assert collect(same, False)["episodes"] == 2  # the same setting resumes
    assert {e["exploration_std"] for e in load_dataset(tmp_path).episodes} == {0.1}
    with pytest.raises(ConfigError):
        CollectConfig("peg_insert", explore_std=-1.0)


def test_the_exploration_stream_leaves_the_earlier_ones_unchanged():
    # Episodes collected before the exploration stream existed must replay the same, and
    # so must those from before the watcher's streams (an intervention's), added after it.
    before = np.random.SeedSequence(1234).spawn(5)
    for (name, rng), old in zip(episode_rngs(1234).items(), before, strict=False):
        assert name != "explore"
        np.testing.assert_array_equal(rng.random(4), np.random.default_rng(old).random(4))
    names = list(episode_rngs(1234))
    assert names[5] == "explore" and all(n.startswith("watcher") for n in names[6:])
