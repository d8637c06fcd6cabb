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

import json
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from teleguide.data.reader import Dataset, load_dataset
from teleguide.data.schema import ACTION
from teleguide.data.transitions import Transitions, build_transitions
from teleguide.errors import CheckpointError
from teleguide.learn import checkpoint, heldout
from teleguide.learn.calibration import Calibration
from teleguide.learn.config import LearnConfig
from teleguide.learn.export import OLDER_OBSERVATION
from teleguide.learn.folds import FOLDS_DIR, HeldOutRisks, cross_validated
from teleguide.learn.networks import Model
from teleguide.learn.risk import RISK_FILE, Risk, RiskName


def learn_config(info: dict) -> LearnConfig:
    """The :class:`LearnConfig` a checkpoint's ``config.json`` records (fields it does not
    record, from checkpoints older than them, keep their defaults)."""
    known = {f.name for f in fields(LearnConfig)}
    values: dict[str, Any] = {
        k: tuple(v) if isinstance(v, list) else v for k, v in info["learn"].items()
    }
    values.setdefault("chunk_frames", 0)  # older checkpoints have no chunk direction
    return LearnConfig(**{k: v for k, v in values.items() if k in known})


def _transitions(
    info: dict, config: LearnConfig, dataset: Dataset, episodes: Sequence[int] | None
) -> Transitions:
    """``episodes`` of ``dataset`` (all with None) as the checkpoint of ``info`` reads them."""
    recorded = info["dataset"]
    return build_transitions(
        dataset,
        config.horizon,
        observation_keys=recorded.get("observation_keys", OLDER_OBSERVATION),
        action_key=recorded.get("action_key", ACTION),
        episodes=episodes,
    )


@dataclass(frozen=True)
class Trained:
    """A checkpoint and the episodes of its dataset it was trained, calibrated and scored
    on, as transitions (``fit`` is ``train`` for a model that kept no calibration
    episodes; ``held`` its held-out, or validation, episodes)."""

    directory: Path
    model: Model
    info: dict
    calibration: Calibration
    config: LearnConfig
    dataset: Dataset
    train: Transitions
    fit: Transitions
    held: Transitions

    def transitions(self, dataset: Dataset, episodes: Sequence[int] | None) -> Transitions:
        """``episodes`` of ``dataset`` (all with None) as this model reads them."""
        return _transitions(self.info, self.config, dataset, episodes)

    def configured_risk(self) -> tuple[Risk, np.ndarray]:
        """The checkpoint's fitted warning (its ``risk.json``, threshold included) and its
        raw risk at every held-out frame."""
        path = self.directory / RISK_FILE
        try:
            risk = Risk.from_dict(json.loads(path.read_text()))
        except (OSError, ValueError, CheckpointError) as error:
            raise CheckpointError(f"{path}: {error}") from None
        scores = heldout.scores(self.model, self.held)
        return risk, risk.raw(*heldout.risk_inputs(risk, scores, self.calibration))


def load_trained(model_dir: Path | str) -> Trained:
    """The checkpoint at ``model_dir`` in eval mode, with its episodes; refused, naming
    the folder, when its dataset no longer holds what it was trained on (checkpoints
    from before the training fingerprint are taken as they are)."""
    model_dir = Path(model_dir)
    model, info, calibration = checkpoint.load(model_dir)
    model.eval()
    config = learn_config(info)
    recorded = info.get("dataset", {})
    missing = [k for k in ("root", "train_episodes", "heldout_episodes") if k not in recorded]
    if missing:
        raise CheckpointError(
            f"{model_dir}: its config.json does not record the dataset's {missing}; "
            "train it again with this version to score it"
        )
    dataset = load_dataset(recorded["root"], labels=recorded.get("labels"))
    train = _transitions(info, config, dataset, recorded["train_episodes"])
    seen = checkpoint.fingerprint([train.observations, train.actions])
    if seen != recorded.get("fingerprint", seen):
        raise CheckpointError(
            f"{model_dir}: its training episodes in {recorded['root']} are not what it was "
            "trained on (the dataset changed); its warning cannot be refitted"
        )
    calibration_ids = recorded.get("calibration_episodes") or []
    fit = _transitions(info, config, dataset, calibration_ids) if calibration_ids else train
    held = _transitions(info, config, dataset, recorded["heldout_episodes"])
    return Trained(model_dir, model, info, calibration, config, dataset, train, fit, held)


def score(
    model_dir: Path | str,
    dataset_dir: Path | str | None = None,
    labels: Path | str | None = None,
    risk: RiskName | None = None,
    false_alarm_target: float | None = None,
) -> tuple[dict, Risk]:
    """``metrics.json``'s content for the scored episodes, and the configured risk with its
    threshold. ``dataset_dir`` None: the model's own held-out (or validation) episodes."""
    trained = load_trained(model_dir)
    config = trained.config
    if risk is not None:  # checked as the config is rebuilt
        config = replace(config, risk=risk)
    if false_alarm_target is not None:
        config = replace(config, false_alarm_target=false_alarm_target)
    target, held = trained.dataset, trained.held
    if dataset_dir is not None:
        target = load_dataset(dataset_dir, labels=labels)
        held = trained.transitions(target, None)
    metrics, fitted, _ = _evaluate(trained, config, target, held)
    pooled = fold_risks(model_dir, config) if dataset_dir is None else None
    if pooled is not None:  # the cross-validated figures, scored again alike
        block = cross_validated(pooled, config.horizon, target.fps, seed=config.seed)
        metrics["cross_validated"] = block | {
            "folds": len(_folds(model_dir)),
            "risk": heldout.chosen_risk(config),
        }
    return metrics, fitted


def _folds(model_dir: Path | str) -> list[Path]:
    """The fold checkpoints of a model trained with ``--folds``: the ``K`` its
    ``metrics.json`` names (none without), each required."""
    path = Path(model_dir, "metrics.json")
    block = json.loads(path.read_text()).get("cross_validated") if path.is_file() else None
    if block is None:
        return []
    folds = [Path(model_dir, FOLDS_DIR, str(k)) for k in range(int(block["folds"]))]
    missing = [str(f) for f in folds if not (f / "config.json").is_file()]
    if missing:
        raise CheckpointError(f"{path} names {len(folds)} folds; missing {missing}")
    return folds


def held_out_risks(model_dir: Path | str, config: LearnConfig | None = None) -> HeldOutRisks:
    """The model's held-out risks (its configured risk, refitted as in training, and the
    time and logistic references), or with ``config`` its risk and false-alarm target."""
    trained = load_trained(model_dir)
    config = trained.config if config is None else replace(trained.config, **_asked(config))
    return _evaluate(trained, config, trained.dataset, trained.held)[2]


def fold_risks(model_dir: Path | str, config: LearnConfig | None = None) -> HeldOutRisks | None:
    """The held-out risks of every fold of a model trained with ``--folds``, pooled (None
    for a model without folds); ``config`` as for :func:`held_out_risks`."""
    folds = _folds(model_dir)
    if not folds:
        return None
    return HeldOutRisks.pooled([held_out_risks(fold, config) for fold in folds])


def _asked(config: LearnConfig) -> dict:
    """The fields of ``config`` that scoring may change (the configured risk, its target)."""
    return {"risk": config.risk, "false_alarm_target": config.false_alarm_target}


def _evaluate(
    trained: Trained, config: LearnConfig, target: Dataset, held: Transitions
) -> tuple[dict, Risk, HeldOutRisks]:
    """:func:`teleguide.learn.heldout.evaluate` of ``trained`` on ``held`` of ``target``."""
    return heldout.evaluate(
        trained.model,
        trained.calibration,
        target,
        train=trained.train,
        fit=trained.fit,
        held=held,
        config=config,
    )
