"""The oracle asks for the motion the goal needs, and the agreement measure scores a
direction by its cosine with it: 1 for the oracle's own correction, -1 for its opposite."""

from __future__ import annotations

import numpy as np
import pytest

from teleguide.data.schema import CONTACT, ENVIRONMENT, STATE, action_slices
from teleguide.diagnostics.agreement import (
    Approach,
    approach_frames,
    away_from_usual,
    cosines,
    observations,
    summary,
)
from teleguide.diagnostics.approach import Layout, follower_joints
from teleguide.diagnostics.oracle import CAP, TOLERANCE, joint_velocities, oracle_velocity
from teleguide.errors import ConfigError
from teleguide.robot.kinematics import ArmKinematics
from teleguide.sim.episode import episode_frames
from teleguide.sim.rollout import run_episode
from teleguide.sim.scene import SceneConfig
from teleguide.sim.tasks import get_task

KEYS = (STATE, ENVIRONMENT, CONTACT)
KIN = ArmKinematics(SceneConfig().follower)


def _cup(offset_xy, height) -> tuple[np.ndarray, list[str]]:
    """Cup features with the cup ``offset_xy`` from its mark and ``height`` above it."""
    names = get_task("cup_handover").feature_names()
    x = np.zeros(len(names))
    target = np.array([0.45, -0.22, SceneConfig().table_height])
    cup = target + np.array([*offset_xy, height])
    for a, t, c in zip("xyz", target, cup, strict=True):
        x[names.index(f"target.{a}")], x[names.index(f"cup.{a}")] = t, c
    x[names.index("cup.qw")] = 1.0
    return x, names


def test_the_oracle_steers_toward_the_goal_and_holds_back_a_misaligned_part():
    x, names = _cup((0.02, 0.0), 0.01)  # off by more than the tolerance, about to touch
    v = oracle_velocity("cup_handover", x, names)
    assert v is not None and v[0] < 0 and abs(v[1]) < 1e-12 and v[2] > 0
    assert np.linalg.norm(v[:2]) == pytest.approx(CAP)
    aligned, _ = _cup((0.5 * TOLERANCE["cup_handover"], 0.0), 0.01)
    assert oracle_velocity("cup_handover", aligned, names)[2] == 0.0  # going in is the operator's
    high, _ = _cup((0.02, 0.0), 0.05)  # misaligned but well above: nothing to hold back yet
    assert oracle_velocity("cup_handover", high, names)[2] == 0.0
    far, _ = _cup((0.0, 0.0), 0.30)
    assert oracle_velocity("cup_handover", far, names) is None


@pytest.fixture(scope="module")
def peg_trial():
    """A factr peg trial's observations, its layout and its final approach."""
    frames = episode_frames(run_episode("peg_insert", "factr", "intermediate", 70_000))
    layout = Layout.of(KEYS, get_task("peg_insert").feature_names())
    obs = observations(frames, KEYS, "the trial")
    approach = approach_frames("peg_insert", layout, obs)
    assert len(approach.rows) > 5, "the trial never reached the final approach"
    return layout, obs, approach


def test_the_oracles_own_correction_agrees_and_its_opposite_disagrees(peg_trial):
    layout, obs, approach = peg_trial
    x = obs[approach.rows]
    own = np.zeros((len(x), 16))
    slices = action_slices()
    for i, (s, v) in enumerate(zip(x, approach.oracle, strict=True)):
        for side, dq in joint_velocities(
            "peg_insert", KIN, follower_joints(s[layout.state]), v
        ).items():
            own[i, slices[side]] = dq
    full, _ = cosines("peg_insert", layout, KIN, x, own, approach.oracle)
    moving = np.linalg.norm(approach.oracle, axis=1) > 0
    np.testing.assert_allclose(full[moving], 1.0, atol=1e-6)
    full, _ = cosines("peg_insert", layout, KIN, x, -own, approach.oracle)
    np.testing.assert_allclose(full[moving], -1.0, atol=1e-6)
    none, _ = cosines("peg_insert", layout, KIN, x, np.zeros_like(own), approach.oracle)
    assert np.isnan(none).all()  # no correction, no direction


def test_the_summary_pools_frames_with_an_interval_over_episodes():
    values = np.array([1.0, 1.0, -1.0, np.nan, 0.5, 0.5])
    episodes = np.array([0, 0, 1, 1, 2, 2])
    s = summary(values, episodes, draws=500)
    assert s["mean"] == pytest.approx(0.4) and s["frames"] == 5 and s["episodes"] == 3
    assert s["low"] <= s["mean"] <= s["high"] and s["positive"] == pytest.approx(0.8)
    assert np.isnan(summary(np.array([np.nan]), np.array([0]))["mean"])


def test_away_from_the_usual_goal():
    part = np.zeros((2, 3))
    oracle = np.array([[0.01, 0.0, 0.0], [-0.01, 0.0, 0.0]])  # this goal: +x, then -x
    approach = Approach(np.arange(2), oracle, part, part + oracle)
    usual = np.array([0.05, 0.0, 0.0])  # goals are usually along +x
    np.testing.assert_array_equal(away_from_usual(approach, usual), [False, True])


def test_a_layout_without_object_features_is_refused():
    with pytest.raises(ConfigError, match="environment_state"):
        Layout.of((STATE, CONTACT), [])
