"""The trace prints the final approach of one trial, frame by frame."""

import numpy as np


def test_the_trace_shows_the_approach_and_no_lift_across_only(load_example, tiny_model, capsys):
    example = load_example("trace_hold_back")
    example.main(example.Args(seed=4, model=tiny_model, method="factr", time_limit=20.0))
    out = capsys.readouterr().out
    rows = [line.split("|")[1:-1] for line in out.splitlines()[3:] if line.startswith("| ")]
    assert out.startswith("peg_insert seed 4 (intermediate), factr:")
    assert len(rows) > 5  # an intermediate operator's peg reaches the hole within 20 s
    over = np.array([float(r[0 + 1]) for r in rows])
    assert (over < 100.0).all()  # the approach: 10 cm over the goal at most
    # The default direction moves the tools across only: it lifts nothing.
    assert all(float(r[4]) == 0.0 for r in rows)
