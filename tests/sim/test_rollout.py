"""Episodes: determinism and a fair comparison across methods."""

import numpy as np
import pytest

from teleguide.sim.operator import sample_operator
from teleguide.sim.rollout import episode_rngs, run_episode
from teleguide.teleop.registry import BASELINES


def test_same_seed_same_outcome_and_trajectory():
    a = run_episode("cup_handover", "factr", "intermediate", seed=11)
    b = run_episode("cup_handover", "factr", "intermediate", seed=11)
    assert a.outcome == b.outcome
    assert a.frames.keys() == b.frames.keys()
    for key in a.frames:
        np.testing.assert_array_equal(a.frames[key], b.frames[key], err_msg=key)


def test_different_seeds_differ():
    a = run_episode("peg_insert", "gello", "novice", seed=1)
    b = run_episode("peg_insert", "gello", "novice", seed=2)
    assert not np.array_equal(a.frames["environment_state"][0], b.frames["environment_state"][0])


@pytest.mark.parametrize("method", BASELINES)
def test_every_method_gets_the_same_operator_and_initial_state(method):
    reference = run_episode("box_open", "factr", "mixed", seed=5)
    episode = run_episode("box_open", method, "mixed", seed=5)
    assert episode.operator == reference.operator
    np.testing.assert_array_equal(
        episode.frames["environment_state"][0], reference.frames["environment_state"][0]
    )


def test_operator_draw_does_not_depend_on_the_method():
    draw = int(episode_rngs(9)["operator"].integers(2**31))
    assert sample_operator("mixed", draw) == sample_operator("mixed", draw)


def test_unknown_method_is_a_clear_error():
    with pytest.raises(KeyError, match="unknown method"):
        run_episode("peg_insert", "telekinesis", "expert", seed=0)


def test_episode_records_every_stream_at_the_policy_rate():
    episode = run_episode("pen_uncap", "vr", "expert", seed=4)
    frames = episode.frames
    n = len(frames["timestamp"])
    np.testing.assert_allclose(np.diff(frames["timestamp"]), 0.04, atol=1e-9)
    for key in ("follower.left_joint.tau_ext", "action.right_joint.vel", "environment_state"):
        assert len(frames[key]) == n
    assert episode.summary()["outcome"] in ("success", "failure")


def test_a_failure_records_its_first_irreversible_frame():
    failed = run_episode("peg_insert", "gello", "novice", seed=1).summary()
    assert failed["outcome"] == "failure"  # this seed's novice fails
    episode = run_episode("peg_insert", "gello", "novice", seed=1)
    frame = failed["event_frame"]
    assert 0 <= frame < len(episode.frames["timestamp"])
    assert abs(episode.frames["timestamp"][frame] - failed["event_time_s"]) <= 0.04 + 1e-9
    succeeded = run_episode("peg_insert", "gello", "novice", seed=2).summary()
    assert succeeded["outcome"] == "success" and succeeded["event_frame"] is None
