"""``benchmarks/direction_agreement.py`` runs end to end on a small model and prints one
row per direction and split; a shifted-goal episode really has its goal moved."""

from __future__ import annotations

import json

import numpy as np

from teleguide.sim.rollout import run_episode
from teleguide.sim.tasks import get_task


def test_it_prints_every_direction_on_every_split(load_benchmark, tiny_model, capsys, tmp_path):
    script = load_benchmark("direction_agreement")
    rows = tmp_path / "rows.json"
    args = script.Args("peg_insert", tiny_model, shifted=1, fresh=1, draws=50, workers=1, json=rows)
    script.main(args)
    out = capsys.readouterr().out
    labels = (
        "actor",
        "chunk",
        "prior",
        "value_gradient (Q~)",
        "value_gradient (goal value)",
        "default (goal value, across only)",
        "goal value across, near-term value holding back",
    )
    for label in labels:
        assert f"| {label} | held-out |" in out
        assert f"| {label} | fresh |" in out
        assert f"| {label} | shifted goal |" in out
    # The directions that hold back, and where they do it beside the oracle.
    assert (
        "| goal value across, near-term value holding back | fresh | "
        in out.split("Holding back")[1]
    )
    written = json.loads(rows.read_text())  # the same rows, for the rescue plot
    assert {(r["direction"], r["split"]) for r in written} >= {(d, "fresh") for d in labels}
    assert all(set(r["3d"]) >= {"mean", "low", "high", "frames"} for r in written)


def test_a_shifted_goal_moves_the_cup_target_and_the_pegs_hole():
    names = get_task("cup_handover").feature_names()
    at = [names.index(f"target.{a}") for a in "xy"]
    plain = run_episode("cup_handover", "factr", "expert", 5, time_limit=0.2)
    moved = run_episode(
        "cup_handover", "factr", "expert", 5, time_limit=0.2, goal_shift=(0.05, -0.02)
    )
    delta = moved.frames["environment_state"][0, at] - plain.frames["environment_state"][0, at]
    np.testing.assert_allclose(delta, [0.05, -0.02], atol=1e-9)
    # The peg's hole is where the left hand presents it: the presentation point moves.
    shift = (0.0, 0.03)
    plain = run_episode("peg_insert", "factr", "expert", 5)
    moved = run_episode("peg_insert", "factr", "expert", 5, goal_shift=shift)
    names = get_task("peg_insert").feature_names()
    y = names.index("socket.y")
    lifted = plain.frames["environment_state"][-1, y], moved.frames["environment_state"][-1, y]
    assert abs(lifted[1] - lifted[0] - 0.03) < 0.01


def test_the_hold_back_tables_print(load_benchmark, tiny_model, capsys):
    script = load_benchmark("hold_back_signals")
    script.main(script.Args("peg_insert", tiny_model, settings=(0.02, 0.04, 0.005)))
    out = capsys.readouterr().out
    for title in ("Training frames 0-8 mm", "Where the goal value peaks", "5 mm move across"):
        assert title in out
    grid = [line for line in out.splitlines() if line.startswith("| -2 |")]
    assert len(grid) == 1 and len(grid[0].split("|")) == 2 + 1 + 11  # eleven offsets
    # Holding back is scored on the held-out approach frames (the tiny model's episodes
    # reach the hole), for the defaults and the one triple given.
    assert "No held-out frames" not in out
    held = out.split("Holding back on")[-1]
    assert held.count("\n| 0.04 | 0.12 | 5 |") == 1 and held.count("\n| 0.02 | 0.04 | 5 |") == 1
