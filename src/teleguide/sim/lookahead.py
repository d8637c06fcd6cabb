"""Fit a trained checkpoint's look-ahead model (the ``model`` direction's) and its
takeover model (the ``intervention`` direction's) on the simulated platform's geometry:
the arms' bases and couplings, as the directions run with them
(:func:`teleguide.sim.rollout.with_direction`)."""

from __future__ import annotations

import json
from pathlib import Path

from teleguide.assist.guidance import GuidanceConfig
from teleguide.data.reader import Dataset, load_dataset
from teleguide.data.transitions import Transitions, build_transitions
from teleguide.errors import CheckpointError
from teleguide.learn.config import LearnConfig
from teleguide.learn.dynamics import chunk_examples, train_dynamics
from teleguide.learn.export import DYNAMICS_META, TAKEOVER_FILE, TAKEOVER_META, NumpyModel
from teleguide.learn.intervention import intervened, takeover_examples, train_takeover
from teleguide.learn.value_gradient import ValueGradient
from teleguide.sim.rollout import with_direction
from teleguide.sim.tasks import get_task


def _training_geometry(
    model_dir: Path, config: LearnConfig, what: str
) -> tuple[NumpyModel, ValueGradient, Dataset, Transitions]:
    """The checkpoint in ``model_dir``, its task's geometry (the value gradient's), its
    dataset and the transitions of its training episodes (every one but the held out)."""
    model = NumpyModel.load(model_dir)
    info = json.loads((model_dir / "config.json").read_text())["dataset"]
    tasks = [t for t in info.get("tasks", []) if t]
    if len(tasks) != 1:
        raise CheckpointError(
            f"{model_dir}: {what} is fitted on one task's geometry; the checkpoint's dataset "
            f"has tasks {tasks}"
        )
    geometry = with_direction(
        model, get_task(tasks[0]), GuidanceConfig(direction="value_gradient", gradient_value="goal")
    )
    assert isinstance(geometry, ValueGradient)
    dataset = load_dataset(info["root"], labels=info.get("labels"))
    held = set(info["heldout_episodes"])
    episodes = [e["episode_index"] for e in dataset.episodes if e["episode_index"] not in held]
    t = build_transitions(dataset, config.horizon, model.observation_keys, episodes=episodes)
    return model, geometry, dataset, t


def fit_takeover(model_dir: Path | str, config: LearnConfig) -> dict:
    """Fit and save the takeover model of the checkpoint in ``model_dir`` on its training
    episodes, whose dataset records interventions; returns what ``takeover.json``
    records."""
    model_dir = Path(model_dir)
    for name in (TAKEOVER_FILE, TAKEOVER_META):  # replaced: an older one need not load
        (model_dir / name).unlink(missing_ok=True)
    model, geometry, dataset, t = _training_geometry(model_dir, config, "the takeover model")
    x, v, taken = takeover_examples(geometry, t, intervened(dataset, t))
    assert model.goal_value is not None  # takeover_examples checked it
    return train_takeover(x, v, taken, model.goal_value.inputs, model_dir, config)


def fit_lookahead(model_dir: Path | str, config: LearnConfig) -> dict:
    """Fit and save the look-ahead model of the checkpoint in ``model_dir`` on its
    training episodes (every episode but its held-out ones); returns what
    ``dynamics.json`` records."""
    model_dir = Path(model_dir)
    model, geometry, dataset, t = _training_geometry(model_dir, config, "the look-ahead model")
    x, delta, change = chunk_examples(geometry, t, config.dynamics_frames, dataset.fps)
    assert model.goal_value is not None  # chunk_examples checked it
    train_dynamics(
        x,
        delta,
        change,
        model.goal_value.inputs,
        model_dir,
        config.dynamics_frames,
        config.dynamics_frames / dataset.fps,
        config.dynamics_steps,
        config.dynamics_hidden,
        config.dynamics_members,
        batch_size=config.batch_size,
        seed=config.seed,
    )
    return json.loads((model_dir / DYNAMICS_META).read_text())
