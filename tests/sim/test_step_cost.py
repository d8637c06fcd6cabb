"""``benchmarks/step_cost.py`` reads MuJoCo's timers of a whole episode: its stages are
parts of the step, and the steps add up to the episode's simulated time."""

from __future__ import annotations

import pytest


def test_the_stages_are_parts_of_the_step_and_the_steps_fill_the_episode(load_benchmark):
    from teleguide.sim.rollout import run_episode

    cost = load_benchmark("step_cost").step_cost("peg_insert", "factr", "expert", 0)
    episode = run_episode("peg_insert", "factr", "expert", 0)
    assert cost["outcome"] == (episode.outcome.cause or "success")
    assert cost["simulated"] == pytest.approx(episode.outcome.time, abs=0.05)
    stages = [cost[name] for name in ("collision", "make", "project", "solve")]
    assert all(s >= 0 for s in stages) and sum(stages) < cost["step"]
    assert cost["rows"] >= 0
