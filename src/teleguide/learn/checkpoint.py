"""Checkpoints: ``model.safetensors``, ``config.json``, ``calibration.json``.

Nothing is ever unpickled: weights are safetensors, everything else JSON. Loading
rebuilds the networks from ``config.json`` and checks every tensor's name and shape.
The resumable training state (target critic, optimisers, step, random state) is kept
the same way under ``train_state/``.
"""

from __future__ import annotations

import json
import platform
from dataclasses import asdict
from importlib import metadata
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file, save_file

from teleguide.data.lerobot import write_atomic, write_json
from teleguide.errors import CheckpointError
from teleguide.learn.calibration import Calibration
from teleguide.learn.config import LearnConfig
from teleguide.learn.cql import CQL
from teleguide.learn.networks import Model


def versions() -> dict[str, str]:
    """Versions of what produced a checkpoint."""
    out = {"python": platform.python_version()}
    for name in ("teleguide", "torch", "numpy", "mujoco", "safetensors"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "unknown"
    return out


def build_model(info: dict) -> Model:
    """A model shaped as ``config.json`` describes."""
    learn = info["learn"]
    return Model(
        obs_dim=info["obs_dim"],
        act_dim=info["act_dim"],
        hidden=learn["hidden"],
        depth=learn["depth"],
        q_bound=info["q_bound"],
        ensemble=int(learn.get("ensemble", 0)),  # checkpoints before the ensemble: none
        value=learn.get("actor_objective", "q") == "awr",  # older checkpoints: the q actor
        chunk_candidates=int(learn["chunk_candidates"]) if learn.get("chunk_frames") else 0,
    )


def _trained_state(module: torch.nn.Module) -> dict[str, torch.Tensor]:
    """What the resumable critic-and-actor loop trains: all but the chunk direction,
    which trains after it, from its start (so a finished state resumes with or without it)."""
    return {k: v for k, v in module.state_dict().items() if not k.startswith("chunk.")}


def _save_tensors(path: Path, tensors: dict[str, torch.Tensor]) -> None:
    tensors = {k: v.detach().contiguous().cpu() for k, v in tensors.items()}
    write_atomic(path, lambda tmp: save_file(tensors, str(tmp)))


def _check_and_load(module: torch.nn.Module, path: Path) -> None:
    try:
        tensors = load_file(str(path))
    except Exception as error:  # safetensors raises its own error types
        raise CheckpointError(f"{path}: unreadable safetensors ({error})") from None
    _check_shapes(path, module.state_dict(), tensors)
    module.load_state_dict(tensors)


def _check_shapes(path: Path, expected: dict, tensors: dict, hint: str = "") -> None:
    missing, unknown = sorted(set(expected) - set(tensors)), sorted(set(tensors) - set(expected))
    if missing or unknown:
        raise CheckpointError(f"{path}: missing tensors {missing}, unexpected {unknown}{hint}")
    for name, value in expected.items():
        if tuple(tensors[name].shape) != tuple(value.shape):
            raise CheckpointError(
                f"{path}: {name} has shape {tuple(tensors[name].shape)}, expected "
                f"{tuple(value.shape)}{hint}"
            )


def save(directory: Path, model: Model, info: dict, calibration: Calibration) -> None:
    """Write a checkpoint; ``info`` is the ``config.json`` content (see :func:`model_info`)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    _save_tensors(directory / "model.safetensors", model.state_dict())
    write_json(directory / "config.json", info)
    write_json(directory / "calibration.json", calibration.to_dict())


def model_info(config: LearnConfig, obs_dim: int, act_dim: int, **extra) -> dict:
    """``config.json``: every hyper-parameter, the shapes, versions, and ``extra``."""
    return {
        "learn": asdict(config),
        "obs_dim": obs_dim,
        "act_dim": act_dim,
        "q_bound": config.q_bound,
        "versions": versions(),
        **extra,
    }


def load(directory: Path | str) -> tuple[Model, dict, Calibration]:
    """The model, its ``config.json`` and its calibration, validated."""
    directory = Path(directory)
    try:
        info = json.loads((directory / "config.json").read_text())
        calibration = Calibration.from_dict(
            json.loads((directory / "calibration.json").read_text())
        )
    except (OSError, json.JSONDecodeError) as error:
        raise CheckpointError(f"{directory}: not a checkpoint ({error})") from None
    except ValueError as error:
        raise CheckpointError(f"{directory / 'calibration.json'}: {error}") from None
    model = build_model(info)
    _check_and_load(model, directory / "model.safetensors")
    return model.eval(), info, calibration


def resume_settings(config: LearnConfig) -> dict:
    """The settings a resumed run must share with the run it continues: all but how long
    it runs, how often it logs and saves, and where."""
    settings = json.loads(json.dumps(asdict(config)))  # as state.json gives them back
    # How long, how often, where, and how the held-out episodes are scored after training.
    metrics_only = (
        "risk",
        "risk_uncertainty",
        "risk_smoothing_s",
        "false_alarm_target",
        "folds",
    )
    after_loop = ("chunk_frames", "chunk_candidates", "chunk_steps", "chunk_lr")
    goal_value = (
        "goal_value_steps",
        "goal_value_hidden",
        "goal_value_members",
        "goal_value_radius",
        "near_value_steps",
        "near_value_horizon",
        "near_value_scale",
    )
    for name in (
        "steps",
        "log_every",
        "save_every",
        "device",
        *metrics_only,
        *after_loop,
        *goal_value,
    ):
        settings.pop(name)
    return settings


def save_training_state(
    directory: Path, learner: CQL, step: int, generator: torch.Generator, settings: dict
):
    """Everything needed to continue training exactly where it stopped, and the
    :func:`resume_settings` it was trained with."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    tensors = {f"model.{k}": v for k, v in _trained_state(learner.model).items()}
    tensors |= {f"target.{k}": v for k, v in learner.target.state_dict().items()}
    scalars: dict[str, dict] = {}
    for name, opt in (("critic_opt", learner.critic_opt), ("actor_opt", learner.actor_opt)):
        state = opt.state_dict()
        scalars[name] = {"param_groups": state["param_groups"], "steps": {}}
        for pid, entry in state["state"].items():
            for key, value in entry.items():
                if torch.is_tensor(value) and value.ndim > 0:
                    tensors[f"{name}.{pid}.{key}"] = value
                else:
                    scalars[name]["steps"][f"{pid}.{key}"] = float(value)
    tensors["rng.generator"] = generator.get_state()
    tensors["rng.torch"] = torch.get_rng_state()
    _save_tensors(directory / "state.safetensors", tensors)
    meta = {"step": step, "updates": learner.updates, "settings": settings, **scalars}
    write_json(directory / "state.json", meta)


def load_training_state(
    directory: Path, learner: CQL, generator: torch.Generator, settings: dict
) -> int:
    """Restore :func:`save_training_state`; returns the step to continue from. A state
    saved with other :func:`resume_settings` (other network sizes, losses or data
    settings) is refused with a :class:`CheckpointError`, not half-loaded."""
    directory = Path(directory)
    hint = f"; {directory} was trained with other settings: train into another out directory"
    tensors = load_file(str(directory / "state.safetensors"))
    meta = json.loads((directory / "state.json").read_text())
    saved = meta.get("settings", {})
    changed = {k: (saved[k], v) for k, v in settings.items() if k in saved and saved[k] != v}
    if changed:
        listed = ", ".join(f"{k} {a} -> {b}" for k, (a, b) in changed.items())
        raise CheckpointError(f"cannot resume: {listed}{hint}")
    modules = (("model.", learner.model), ("target.", learner.target))
    parts = [
        {k[len(prefix) :]: v for k, v in tensors.items() if k.startswith(prefix)}
        for prefix, _ in modules
    ]
    for (_, module), part in zip(modules, parts, strict=True):
        _check_shapes(directory / "state.safetensors", _trained_state(module), part, hint)
    for (_, module), part in zip(modules, parts, strict=True):
        module.load_state_dict(part, strict=module is not learner.model or module.chunk is None)
    for name, opt in (("critic_opt", learner.critic_opt), ("actor_opt", learner.actor_opt)):
        state: dict[int, dict] = {}
        for key, value in tensors.items():
            if key.startswith(f"{name}."):
                pid, field = key[len(name) + 1 :].split(".", 1)
                state.setdefault(int(pid), {})[field] = value
        for key, value in meta[name]["steps"].items():
            pid, field = key.split(".", 1)
            state.setdefault(int(pid), {})[field] = torch.tensor(value)
        opt.load_state_dict({"state": state, "param_groups": meta[name]["param_groups"]})
    generator.set_state(tensors["rng.generator"])
    torch.set_rng_state(tensors["rng.torch"])
    learner.updates = int(meta["updates"])
    return int(meta["step"])


def fingerprint(values: list[np.ndarray]) -> str:
    """A short hash of training arrays, to tell which data a model saw."""
    import hashlib

    digest = hashlib.sha256()
    for v in values:
        digest.update(np.ascontiguousarray(v).tobytes())
    return digest.hexdigest()[:16]
