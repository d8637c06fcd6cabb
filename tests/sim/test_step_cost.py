"""``benchmarks/step_cost.py`` reads MuJoCo's timers of a whole episode: its stages are
parts of the step, and the steps add up to the episode's simulated time."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest


def _script():
    path = Path(__file__).parents[2] / "benchmarks" / "step_cost.py"
    spec = importlib.util.spec_from_file_location("step_cost", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_the_stages_are_parts_of_the_step_and_the_steps_fill_the_episode():
    from teleguide.sim.rollout import run_episode

    cost = _script().step_cost("peg_insert", "factr", "expert", 0)
    episode = run_episode("peg_insert", "factr", "expert", 0)
    assert cost["outcome"] == (episode.outcome.cause or "success")
    assert cost["simulated"] == pytest.approx(episode.outcome.time, abs=0.05)
    stages = [cost[name] for name in ("collision", "make", "project", "solve")]
    assert all(s >= 0 for s in stages) and sum(stages) < cost["step"]
    assert cost["rows"] >= 0
