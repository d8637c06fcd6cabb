"""A trained model's failure warning scored again: on the episodes it held out, or on
every episode of another dataset (new operators, a fresh seed range, a recording made
elsewhere with the same features).

Nothing is refitted from the episodes scored: the critic and its calibration are the
checkpoint's, and every risk's combination and threshold are fitted, as in training, on
the model's own calibration episodes (its critic's episodes when it kept none), read
from the dataset it was trained on. That dataset must still hold what the model saw: its
fingerprint is checked. ``--risk`` and ``--false-alarm-target`` may ask for another
configured risk and target than the training run's; every risk is reported either way.
"""

from __future__ import annotations

from dataclasses import fields, replace
from pathlib import Path
from typing import Any

from teleguide.data.reader import load_dataset
from teleguide.data.transitions import Transitions, build_transitions
from teleguide.errors import CheckpointError
from teleguide.learn import checkpoint, heldout
from teleguide.learn.config import LearnConfig
from teleguide.learn.risk import Risk, RiskName


def learn_config(info: dict) -> LearnConfig:
    """The :class:`LearnConfig` a checkpoint's ``config.json`` records (fields it does not
    record, from checkpoints older than them, keep their defaults)."""
    known = {f.name for f in fields(LearnConfig)}
    values: dict[str, Any] = {
        k: tuple(v) if isinstance(v, list) else v for k, v in info["learn"].items()
    }
    values.setdefault("chunk_frames", 0)  # older checkpoints have no chunk direction
    return LearnConfig(**{k: v for k, v in values.items() if k in known})


def score(
    model_dir: Path | str,
    dataset_dir: Path | str | None = None,
    labels: Path | str | None = None,
    risk: RiskName | None = None,
    false_alarm_target: float | None = None,
) -> tuple[dict, Risk]:
    """``metrics.json``'s content for the scored episodes, and the configured risk with its
    threshold. ``dataset_dir`` None: the model's own held-out (or validation) episodes."""
    model_dir = Path(model_dir)
    model, info, calibration = checkpoint.load(model_dir)
    model.eval()
    config = learn_config(info)
    if risk is not None:  # checked as the config is rebuilt
        config = replace(config, risk=risk)
    if false_alarm_target is not None:
        config = replace(config, false_alarm_target=false_alarm_target)
    recorded = info["dataset"]
    source = load_dataset(recorded["root"], labels=recorded.get("labels"))

    def build(dataset, episodes) -> Transitions:
        return build_transitions(
            dataset,
            config.horizon,
            observation_keys=recorded["observation_keys"],
            action_key=recorded["action_key"],
            episodes=episodes,
        )

    train = build(source, recorded["train_episodes"])
    seen = checkpoint.fingerprint([train.observations, train.actions])
    if seen != recorded["fingerprint"]:
        raise CheckpointError(
            f"{model_dir}: its training episodes in {recorded['root']} are not what it was "
            "trained on (the dataset changed); its warning cannot be refitted"
        )
    calibration_ids = recorded.get("calibration_episodes") or []
    fit = build(source, calibration_ids) if calibration_ids else train
    if dataset_dir is None:
        target, held = source, build(source, recorded["heldout_episodes"])
    else:
        target = load_dataset(dataset_dir, labels=labels)
        held = build(target, None)
    return heldout.evaluate(
        model, calibration, target, train=train, fit=fit, held=held, config=config
    )
