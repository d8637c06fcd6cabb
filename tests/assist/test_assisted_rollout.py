"""Assisted methods in closed loop: they run, log what the assistance did, and collect
into a dataset with the assist features."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from teleguide.assist.guidance import GuidanceConfig
from teleguide.data.reader import load_dataset
from teleguide.sim.collect import CollectConfig, collect
from teleguide.sim.rollout import run_episode
from teleguide.teleop.registry import METHODS


@pytest.mark.parametrize("method", ["ours", "ours_const_g", "ours_no_ff", "blend"])
def test_assisted_episode_logs_the_assistance(tiny_model, method):
    episode = run_episode("peg_insert", method, "novice", 3, model=tiny_model)
    f = episode.frames
    n = len(f["timestamp"])
    shapes = {
        "assist.q_norm": (n,),
        "assist.g": (n,),
        "assist.a_assist": (n, 16),
        "assist.dq_des": (n, 14),
        "assist.tau_guide": (n, 14),
    }
    for key, shape in shapes.items():
        assert f[key].shape == shape, key
        assert np.isfinite(f[key]).all(), key
    assert ((f["assist.g"] >= 0) & (f["assist.g"] <= 1)).all()
    assert np.abs(f["assist.tau_guide"]).max() <= GuidanceConfig().tau_max
    step = GuidanceConfig().dq_max / GuidanceConfig().dt_pi
    assert np.abs(f["assist.dq_des"]).max() <= step + 1e-9
    if method == "ours_const_g":
        assert set(f["assist.g"]) == {METHODS[method].fixed_g}
    if method == "blend":
        assert np.abs(f["assist.tau_guide"]).max() > 0  # computed, though never rendered
        assert np.abs(f["leader_torque.left_joint.effort"]).max() < 1.5


def test_without_a_model_assisted_is_factr(tiny_model):
    plain = run_episode("peg_insert", "factr", "intermediate", 2)
    unguided = run_episode("peg_insert", "ours", "intermediate", 2, model=None)
    np.testing.assert_array_equal(
        plain.frames["leader.left_joint.pos"], unguided.frames["leader.left_joint.pos"]
    )
    assert not unguided.frames["assist.tau_guide"].any()


def test_collecting_assisted_episodes_keeps_the_assist_features(tiny_model, tmp_path):
    config = CollectConfig(
        "peg_insert", "ours", episodes=1, operators="novice", seed=3, out=tmp_path, model=tiny_model
    )
    collect(config, progress=False)
    dataset = load_dataset(tmp_path)
    frames = dataset.episode(0)
    assert frames["assist.a_assist"].shape[1] == 16
    assert frames["assist.g"].ndim == 1 and len(frames["assist.g"]) == dataset.num_frames


def test_a_model_of_another_task_is_refused_by_name(tiny_model):
    """The peg model reads peg's observation; on the cup it would read the wrong
    numbers, so it is refused before the episode starts, not mid-run by a shape error."""
    with pytest.raises(ValueError, match=r"cup_handover gives .* another task"):
        run_episode("cup_handover", "ours", "novice", 3, model=tiny_model)


def _seen_and_recorded(model, keys) -> tuple[np.ndarray, np.ndarray]:
    """Each policy tick's observation in an expert peg episode with ``model``, and the
    same frames as training reads them from the recording (the features with memory
    computed from its columns)."""
    from teleguide.data.history import HISTORY_KEYS, history_columns
    from teleguide.sim.episode import episode_frames

    seen: list[np.ndarray] = []

    def watch(run):
        tick = run.guided.policy_tick
        run.guided.policy_tick = lambda t, obs, a: seen.append(obs.copy()) or tick(t, obs, a)

    episode = run_episode("peg_insert", "ours", "expert", 4, model=model, setup=watch)
    rows = episode_frames(episode)
    if any(k in HISTORY_KEYS for k in keys):
        rows = {**rows, **history_columns(rows, "the live episode")}
    recorded = np.concatenate([rows[k].reshape(len(rows[k]), -1) for k in keys], axis=1)
    return np.array(seen), recorded


def test_the_assistance_reads_the_observation_the_model_was_trained_on(tiny_model):
    """Online, each policy tick's observation is the dataset row of that frame: the
    model's features (contact torques included) side by side, as recorded."""
    import json

    keys = json.loads((tiny_model / "config.json").read_text())["dataset"]["observation_keys"]
    assert "observation.contact_torque" in keys  # the default observation
    seen, recorded = _seen_and_recorded(tiny_model, keys)
    assert len(seen) == len(recorded) > 10
    np.testing.assert_allclose(seen, recorded, rtol=1e-6, atol=1e-6)


def test_the_features_with_memory_read_online_as_the_dataset_gives_them(
    collected, tiny_learn, tmp_path
):
    """A model that reads the elapsed time and the contact load sees, at every policy
    tick, the values training computes from the recorded episode."""
    from teleguide.learn.train import train

    keys = (
        "observation.state",
        "observation.environment_state",
        "observation.contact_torque",
        "observation.elapsed",
        "observation.contact_load",
    )
    config = tiny_learn(steps=4, save_every=4, observation_keys=keys)
    train(collected, tmp_path, config, progress=False)
    seen, recorded = _seen_and_recorded(tmp_path, keys)
    assert len(seen) == len(recorded) > 10
    assert seen[:, -15].max() > 1.0  # the elapsed seconds are there
    np.testing.assert_allclose(seen, recorded, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("law", ["correction", "anisotropic"])
def test_every_law_and_the_fitted_warning_run_in_closed_loop(tiny_model, law):
    guidance = GuidanceConfig(law=law, risk="max")
    episode = run_episode("peg_insert", "ours", "novice", 3, model=tiny_model, guidance=guidance)
    f = episode.frames
    assert np.isfinite(f["assist.tau_guide"]).all() and np.isfinite(f["assist.g"]).all()
    assert np.abs(f["assist.tau_guide"]).max() <= guidance.tau_max
    # ours_paper keeps the paper's law, risk and actor whatever the evaluation configures.
    paper = run_episode(
        "peg_insert", "ours_paper", "novice", 3, model=tiny_model, guidance=guidance
    )
    attractor = GuidanceConfig(law="attractor", risk="q", direction="actor", K_max=1.0)
    default = run_episode("peg_insert", "ours", "novice", 3, model=tiny_model, guidance=attractor)
    np.testing.assert_array_equal(
        paper.frames["assist.tau_guide"], default.frames["assist.tau_guide"]
    )


def test_the_checkpoint_carries_its_fitted_warning(tiny_model):
    import json

    from teleguide.learn.export import NumpyModel

    warning = NumpyModel.load(tiny_model).warning
    assert warning is not None
    assert warning.threshold == json.loads((tiny_model / "risk.json").read_text())["threshold"]


def test_the_chunk_directions_run_in_closed_loop_and_the_paper_row_ignores_them(
    collected, tmp_path, tiny_learn
):
    from teleguide.learn.train import train

    config = tiny_learn(steps=20, log_every=5, save_every=10, chunk_frames=3, chunk_steps=15)
    train(collected, tmp_path / "chunk", config, progress=False)
    model = tmp_path / "chunk"
    actor_config = GuidanceConfig(direction="actor", law="attractor", risk="q", K_max=1.0)
    actor = run_episode("peg_insert", "ours", "novice", 3, model=model, guidance=actor_config)
    for direction in ("chunk", "prior"):
        guidance = replace(actor_config, direction=direction)
        episode = run_episode("peg_insert", "ours", "novice", 3, model=model, guidance=guidance)
        f = episode.frames
        assert np.isfinite(f["assist.tau_guide"]).all()
        assert np.abs(f["assist.tau_guide"]).max() <= guidance.tau_max
        assert not np.array_equal(f["assist.a_assist"], actor.frames["assist.a_assist"])
        paper = run_episode("peg_insert", "ours_paper", "novice", 3, model=model, guidance=guidance)
        np.testing.assert_array_equal(
            paper.frames["assist.tau_guide"], actor.frames["assist.tau_guide"]
        )


@pytest.mark.parametrize("value", ["q", "aux", "goal"])
def test_the_value_gradient_direction_runs_in_closed_loop(tiny_model, value):
    guidance = GuidanceConfig(
        direction="value_gradient", gradient_value=value, law="anisotropic", K_max=15.0
    )
    episode = run_episode("peg_insert", "ours", "novice", 3, model=tiny_model, guidance=guidance)
    f = episode.frames
    assert np.isfinite(f["assist.a_assist"]).all()
    assert np.abs(f["assist.tau_guide"]).max() <= guidance.tau_max
    assert episode.outcome.cause  # it ran to an outcome
