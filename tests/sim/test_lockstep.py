"""Episodes in lockstep are the episodes run alone, bit for bit, whatever the batch."""

from __future__ import annotations

from dataclasses import asdict, replace

import numpy as np
import pytest

from teleguide.errors import ConfigError
from teleguide.eval.protocol import EvalConfig, evaluate
from teleguide.sim.cameras import CameraConfig
from teleguide.sim.collect import CollectConfig, collect
from teleguide.sim.episode import Episode
from teleguide.sim.intervention import InterventionConfig
from teleguide.sim.lockstep import Lockstep, LockstepError, lockstep_episodes
from teleguide.sim.rollout import EpisodeArgs, run_episode
from teleguide.sim.tasks import TASKS
from teleguide.teleop.methods import ExplorationConfig


def _alone(args: EpisodeArgs) -> Episode:
    return run_episode(
        args.task,
        args.method,
        args.skill,
        args.seed,
        model=args.model,
        exploration=args.exploration,
        time_limit=args.time_limit,
    )


def _assert_same(alone: Episode, batched: Episode) -> None:
    assert batched.seed == alone.seed
    assert batched.outcome == alone.outcome
    assert batched.attempts == alone.attempts
    assert batched.operator_effort == alone.operator_effort
    assert set(batched.frames) == set(alone.frames)
    for key, column in alone.frames.items():
        np.testing.assert_array_equal(batched.frames[key], column, err_msg=key)


@pytest.mark.parametrize("task", sorted(TASKS))
def test_every_task_is_the_same_alone_and_in_a_batch(task):
    """32 episodes of each task, mixed operators, alone and 16 at a time (slots refilled
    as episodes end): every column the same. Short episodes keep it quick; the next test
    runs whole ones."""
    jobs = [EpisodeArgs(task, "factr", "mixed", 7000 + i, time_limit=0.3) for i in range(32)]
    batched = dict(lockstep_episodes(jobs, 16))
    assert sorted(batched) == list(range(32))
    for i, args in enumerate(jobs):
        _assert_same(_alone(args), batched[i])


@pytest.mark.parametrize(
    ("method", "exploration"), [("factr", 0.0), ("gello", 0.0), ("factr", 0.5)]
)
def test_whole_episodes_end_alike_whatever_the_batch(method, exploration):
    """Whole peg episodes (under factr, an expert's success at 8.2 s and two novices'
    e-stops at 8.2 and 9.5 s; and a time-out) in a batch of 3 with a fourth waiting: the
    same as alone."""
    explore = ExplorationConfig(std=exploration)
    jobs = [
        EpisodeArgs("peg_insert", method, skill, seed, exploration=explore, time_limit=limit)
        for skill, seed, limit in (
            ("expert", 2, None),
            ("novice", 49, 9.0),
            ("mixed", 40, 2.5),
            ("novice", 43, 10.0),
        )
    ]
    three = dict(lockstep_episodes(jobs, 3))
    assert len({len(e.frames["timestamp"]) for e in three.values()}) > 1
    if (method, exploration) == ("factr", 0.0):
        causes = [three[i].outcome.cause for i in range(4)]
        assert causes == ["success", "estop_torque", "timeout", "estop_torque"]
    for i, args in enumerate(jobs):
        _assert_same(_alone(args), three[i])


@pytest.mark.parametrize("method", ["ours", "ours_no_ff", "ours_paper"])
def test_assisted_episodes_are_the_same_alone_and_in_a_batch(method, tiny_model):
    """The guidance's policy ticks and servo filter run per slot: its logged intensity,
    direction and torque, and everything else, the same as alone."""
    jobs = [
        EpisodeArgs("peg_insert", method, "novice", 3 + i, model=tiny_model, time_limit=1.0 + i)
        for i in range(3)
    ]
    batched = dict(lockstep_episodes(jobs, 2))
    for i, args in enumerate(jobs):
        alone = _alone(args)
        assert "assist.g" in alone.frames
        _assert_same(alone, batched[i])


def test_collect_writes_the_same_dataset_in_lockstep(tmp_path):
    """A collection in lockstep, in this process or a batch per worker, is the
    collection run alone, byte for byte."""
    base = CollectConfig(task="peg_insert", episodes=3, seed=12, operators="expert")
    ways = {"alone": (1, 1), "lockstep": (2, 1), "lockstep, two workers": (2, 2)}
    summaries = {
        name: collect(replace(base, out=tmp_path / name, batch=batch, workers=workers), False)
        for name, (batch, workers) in ways.items()
    }
    reference = tmp_path / "alone"
    files = sorted(p.relative_to(reference) for p in reference.rglob("*") if p.is_file())
    assert files
    for name in ways:
        assert summaries[name] == summaries["alone"]
        for path in files:
            written = (tmp_path / name / path).read_bytes()
            assert written == (reference / path).read_bytes(), (name, path)


def test_evaluate_gives_the_same_trials_in_lockstep(tmp_path):
    """Trials in lockstep (factr), beside a method run alone (vr), in this process and a
    batch per worker: the same records as alone."""
    base = EvalConfig(
        tasks=("pen_uncap",), methods=("factr", "vr"), trials=3, time_limit=2.0, workers=1
    )
    ways = {"alone": (1, 1), "lockstep": (3, 1), "lockstep, two workers": (2, 2)}
    records = {
        name: [
            asdict(r)
            for r in evaluate(replace(base, out=tmp_path / name, batch=b, workers=w), False)
        ]
        for name, (b, w) in ways.items()
    }
    assert len(records["alone"]) == 6
    for name in ways:
        assert records[name] == records["alone"], name


@pytest.mark.parametrize(
    "args",
    [
        EpisodeArgs("peg_insert", "vr", "expert", 0),
        EpisodeArgs("peg_insert", "blend", "expert", 0),
        EpisodeArgs("peg_insert", "factr", "expert", 0, cameras=CameraConfig(("front",))),
        EpisodeArgs("peg_insert", "factr", "expert", 0, intervention=InterventionConfig()),
    ],
)
def test_lockstep_refuses_what_it_does_not_run(args):
    with pytest.raises(LockstepError, match="lockstep"):
        Lockstep(2).seat(0, 0, args)


def test_collect_refuses_a_batch_lockstep_cannot_run_and_defaults_to_one():
    with pytest.raises(ConfigError, match="--batch 4: lockstep runs"):
        CollectConfig(task="peg_insert", method="vr", batch=4)
    assert CollectConfig(task="peg_insert", method="vr").episodes_together == 1
    assert CollectConfig(task="peg_insert").episodes_together > 1
    with pytest.raises(ConfigError, match="batch must be >= 1"):
        CollectConfig(task="peg_insert", batch=0)
