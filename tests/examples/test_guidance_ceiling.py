"""The oracle direction of the ceiling example moves the part toward its goal at the
speed it states, passes the operator's command through outside the approach, and a trial
of each law runs end to end within the guidance's bounds."""

import numpy as np
import pytest

from teleguide.data.schema import CONTACT, ENVIRONMENT, STATE, action_slices
from teleguide.diagnostics.approach import follower_joints, goal_error
from teleguide.diagnostics.oracle import OracleDirection, relative_velocity
from teleguide.learn.export import NumpyModel
from teleguide.robot.kinematics import ArmKinematics
from teleguide.sim.episode import episode_frames
from teleguide.sim.rollout import run_episode
from teleguide.sim.scene import SceneConfig
from teleguide.sim.tasks import get_task


@pytest.fixture(scope="module")
def approach_frames():
    """Observations of a factr peg trial in its final approach, with their offsets."""
    frames = episode_frames(run_episode("peg_insert", "factr", "intermediate", 70_000))
    names = get_task("peg_insert").feature_names()
    kept = []
    parts = [frames[k] for k in (STATE, ENVIRONMENT, CONTACT)]  # the default observation
    for s, env, tau in zip(*parts, strict=True):
        err = goal_error("peg_insert", env, names, window=0.10)
        if err is not None and np.linalg.norm(err[:2]) > 0.001:
            kept.append((np.concatenate([s, env, tau]), err))
    assert kept, "the trial never reached the final approach"
    return kept


@pytest.mark.parametrize("gain, cap", [(6.0, 0.03), (50.0, 0.01)])
def test_the_correction_closes_on_the_goal_at_the_stated_speed(
    tiny_model, approach_frames, gain, cap
):
    oracle = OracleDirection(NumpyModel.load(tiny_model), "peg_insert", gain, cap, 0.10)
    kin = ArmKinematics(SceneConfig().follower)
    for s, err in approach_frames[:: max(1, len(approach_frames) // 10)]:
        da = oracle.correction(s)
        joints = follower_joints(s[oracle.layout.state])
        v = relative_velocity(
            "peg_insert", kin, joints, {k: da[j] for k, j in action_slices().items()}
        )
        wanted = gain * err[:2] * min(1.0, cap / (gain * np.linalg.norm(err[:2])))
        np.testing.assert_allclose(v[:2], wanted, atol=1e-6)
        assert v[2] >= -1e-9  # it may hold the peg back, never push it down


def test_without_gain_it_suggests_the_operators_own_command(tiny_model, approach_frames):
    oracle = OracleDirection(
        NumpyModel.load(tiny_model), "peg_insert", 0.0, 0.03, 0.1, hold_back=False
    )
    s = np.stack([s for s, _ in approach_frames[:3]])
    a = np.random.default_rng(0).normal(size=(3, oracle.act_dim))
    q, _, suggested = oracle.evaluate(s, a)
    np.testing.assert_allclose(suggested, a)
    np.testing.assert_allclose(q, NumpyModel.load(tiny_model).score(s, a)[0])


@pytest.mark.parametrize("law", ["attractor", "correction", "anisotropic"])
def test_a_ceiling_trial_runs(load_example, tiny_model, law):
    example = load_example("guidance_ceiling")
    args = example.Args("peg_insert", tiny_model, trials=1)
    name, i, cause, time, g, torque = example.trial((args, ("x", law, 15.0, "const"), 0))
    assert name == "x" and i == 0 and isinstance(cause, str) and time > 0
    assert np.isnan(g) or g == pytest.approx(1.0, abs=0.05)
    assert np.isnan(torque) or 0.0 <= torque <= 0.8 + 1e-9  # GuidanceConfig.tau_max
