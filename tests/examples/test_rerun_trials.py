"""The re-run example gives a recorded trial again, bit for bit, under the same code."""

import json

from teleguide.sim.rollout import run_episode


def test_a_recorded_trial_comes_out_the_same_again(load_example, tmp_path, capsys):
    example = load_example("rerun_trials")
    episode = run_episode("peg_insert", "factr", "expert", 5, time_limit=0.4)
    record = {
        "task": "peg_insert",
        "skill": "expert",
        "seed": 5,
        "cause": episode.outcome.cause,
        "time_s": float(episode.outcome.time),
        "time_limit": 0.4,
    }
    trials = tmp_path / "trials.jsonl"
    trials.write_text(json.dumps(record) + "\n")
    example.main(example.Args(trials, tmp_path, method="factr", per_task=1, workers=1))
    out = capsys.readouterr().out
    assert "1 of 1 outcomes and 1 of 1 end times the same" in out
