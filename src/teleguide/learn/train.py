"""``teleguide train``: a dataset in, a calibrated checkpoint and its metrics out.

Episodes are split (seeded, stratified by outcome) into training and held-out sets, and
a share of the training episodes is kept from the critic to fit the failure warning on;
the critic and actor train on the rest; calibration uses their scores; the metrics, with
two reference scores beside the critic's, use the held-out episodes.
Training is resumable from ``OUT/train_state`` and deterministic for a seed.
"""

from __future__ import annotations

import csv
import importlib.util
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from teleguide.data.lerobot import write_atomic, write_json
from teleguide.data.reader import Dataset, load_dataset
from teleguide.data.schema import ENVIRONMENT
from teleguide.data.transitions import Transitions, build_transitions
from teleguide.errors import ConfigError, DatasetError
from teleguide.learn import checkpoint, heldout
from teleguide.learn.calibration import calibrate
from teleguide.learn.chunk import train_chunk
from teleguide.learn.config import LearnConfig
from teleguide.learn.cql import CQL
from teleguide.learn.folds import FOLDS_DIR, HeldOutRisks, assign_folds, cross_validated
from teleguide.learn.goal_value import goal_inputs, train_goal_value, train_near_value
from teleguide.learn.networks import Model
from teleguide.learn.risk import RISK_FILE
from teleguide.strict_json import dumps


def split_episodes(
    dataset: Dataset, fraction: float, seed: int, among: list[int] | None = None
) -> tuple[list[int], list[int]]:
    """Kept and held-out episode indices (of ``among``, default all), the same fraction
    of each outcome held out."""
    rng = np.random.default_rng(seed)
    pool = set(dataset.labels) if among is None else set(among)
    kept, held = [], []
    for success in (True, False):
        group = [i for i, lab in sorted(dataset.labels.items()) if lab.success == success]
        group = [i for i in group if i in pool]
        rng.shuffle(group)
        k = round(fraction * len(group))
        if len(group) >= 2:
            k = min(max(k, 1), len(group) - 1)
        held += group[:k]
        kept += group[k:]
    return sorted(kept), sorted(held)


def split_for(
    dataset: Dataset, config: LearnConfig, held: list[int] | None = None
) -> tuple[list[int], list[int], list[int]]:
    """The critic's episodes, the calibration episodes (the risk is fitted on them; may
    be empty) and the scored episodes, as ``config`` asks; ``held``: a fold's scored
    episodes instead (every other episode trains, its calibration share as usual)."""
    if held is not None:
        train_ids, held_ids = sorted(set(dataset.labels) - set(held)), sorted(held)
    elif config.heldout_skill is None:
        train_ids, held_ids = split_episodes(dataset, config.heldout_fraction, config.seed)
    else:
        train_ids, held_ids = split_by_skill(dataset, config.heldout_skill)
    if config.split == "validation" and held is None:  # the held-out ones take no part
        train_ids, held_ids = split_episodes(
            dataset, config.heldout_fraction, config.seed + 1, among=train_ids
        )
    calibration_ids: list[int] = []
    if config.calibration_fraction > 0:
        train_ids, calibration_ids = split_episodes(
            dataset, config.calibration_fraction, config.seed + 2, among=train_ids
        )
    return train_ids, calibration_ids, held_ids


def split_by_skill(dataset: Dataset, skill: str) -> tuple[list[int], list[int]]:
    """Training episodes (every other skill) and held-out ones (every episode of
    ``skill``), from the episodes' ``skill`` metadata."""
    held = sorted(int(e["episode_index"]) for e in dataset.episodes if e.get("skill") == skill)
    train = sorted(int(e["episode_index"]) for e in dataset.episodes if e.get("skill") != skill)
    if not held or not train:
        skills = sorted({str(e.get("skill", "unrecorded")) for e in dataset.episodes})
        raise ConfigError(
            f"LearnConfig.heldout_skill {skill!r} leaves no training or no held-out episodes "
            f"in {dataset.root} (its skills: {', '.join(skills)})"
        )
    return train, held


def bootstrap_weights(t: Transitions, members: int, seed: int) -> np.ndarray:
    """Each transition's weight for each ensemble member, ``(N, members)``: a Poisson(1)
    count per *episode* and member (frames of one episode are not independent draws)."""
    episodes, inverse = np.unique(t.episode_index, return_inverse=True)
    counts = np.random.default_rng(seed).poisson(1.0, (len(episodes), members))
    return counts[inverse].astype(np.float32)


def _tensors(t: Transitions, model: Model, config: LearnConfig) -> dict[str, torch.Tensor]:
    norm = model.norm
    as_t = lambda x: torch.as_tensor(x, device=config.device)  # noqa: E731
    with torch.no_grad():
        data = {
            "s": norm.obs(as_t(t.observations)),
            "u": norm.act(as_t(t.actions)),
            "s2": norm.obs(as_t(t.next_observations)),
            "u2": norm.act(as_t(t.next_actions)),
            "r": as_t(t.rewards),
            "done": as_t(t.dones),
            "y": as_t(t.failure_soon),
        }
    if config.ensemble:
        data["w"] = as_t(bootstrap_weights(t, config.ensemble, config.seed + 3))
    return data


def train(
    dataset_dir: Path | str,
    out_dir: Path | str,
    config: LearnConfig = LearnConfig(),
    labels: Path | str | None = None,
    progress: bool = True,
) -> dict:
    """Train, calibrate, save the checkpoint in ``out_dir`` and return its metrics. With
    the default observation keys, a dataset that lacks some of them (one recorded
    elsewhere) trains on those it has, and says so; keys named otherwise must all be
    there."""
    config = observing_what_is_there(config, load_dataset(dataset_dir, labels=labels), progress)
    # Saturated tanh heads make denormal floats that slow every update 2-5x; flushing
    # them is processor-wide state, so it is switched back off afterwards.
    torch.set_flush_denormal(True)
    try:
        # The folds first: one that cannot resume stops the run before anything is rewritten.
        block = None
        if config.folds > 1:
            block = _cross_validate(dataset_dir, Path(out_dir), config, labels, progress)
        metrics, _ = _train(dataset_dir, out_dir, config, labels, progress)
        if block is not None:
            metrics["cross_validated"] = block
            text = dumps(metrics, indent=2) + "\n"
            write_atomic(Path(out_dir) / "metrics.json", lambda tmp: tmp.write_text(text))
        return metrics
    finally:
        torch.set_flush_denormal(False)


def _cross_validate(
    dataset_dir: Path | str,
    out: Path,
    config: LearnConfig,
    labels: Path | str | None,
    progress: bool,
) -> dict:
    """Train one critic per fold (``OUT/folds/<k>``, the warning alone: no chunk critic,
    goal or near-term value) and pool their held-out risks into ``metrics.json``'s
    ``cross_validated`` block, which it returns. Each fold resumes as a run does."""
    started = time.perf_counter()
    dataset = load_dataset(dataset_dir, labels=labels)
    folds = assign_folds(dataset, config.folds, config.seed)
    parts = []
    for k, held in enumerate(folds):
        if progress:
            print(f"fold {k + 1} of {len(folds)}: {len(held)} episodes held out")
        _, part = _train(dataset_dir, out / FOLDS_DIR / str(k), config, labels, progress, held)
        parts.append(part)
    pooled = HeldOutRisks.pooled(parts)
    block = cross_validated(pooled, config.horizon, dataset.fps, seed=config.seed)
    block |= {
        "folds": len(folds),
        "risk": heldout.chosen_risk(config),
        "fold_episodes": folds,
        # Each fold's own figure, its critic alone (the pooled one compares episodes
        # scored by different critics).
        "fold_time_matched_auroc": [
            p.time_matched_auroc(config.horizon, dataset.fps) for p in parts
        ],
        "training_s": time.perf_counter() - started,  # this run's (resumed: what was left)
    }
    return block


def observing_what_is_there(config: LearnConfig, dataset: Dataset, say: bool = True) -> LearnConfig:
    """``config`` with the default observation keys cut to the features ``dataset`` has
    (printed when ``say`` and some are missing); any other keys as named. A dataset with
    none of the defaults is a one-line error naming what it has."""
    defaults = LearnConfig().observation_keys
    if config.observation_keys != defaults:
        return config
    present = tuple(k for k in defaults if k in dataset.features)
    if present == defaults:
        return config
    if not present:
        raise DatasetError(
            f"{dataset.root}: none of the default observation features {list(defaults)}; it "
            f"has {sorted(dataset.features)} (name them with --observation-keys)"
        )
    if say:
        missing = [k for k in defaults if k not in present]
        print(f"observing {', '.join(present)} (the dataset has no {', '.join(missing)})")
    return replace(config, observation_keys=present)


LOSS_COLUMNS = [
    "step",
    *(f"critic_{k}" for k in ("total", "bellman", "conservative", "fail", "q_data", "q_sampled")),
    "critic_ensemble_fail",
    "critic_value",
    *(f"actor_{k}" for k in ("total", "q_term", "anchor", "regulariser")),
]


@dataclass
class _Run:
    """What a training run is made of, from :func:`_setup` to :func:`_finish`."""

    out: Path
    dataset: Dataset
    labels: Path | None  # the labels file the outcomes came from (None: the metadata's)
    train_ids: list[int]
    calibration_ids: list[int]
    held_ids: list[int]
    train_t: Transitions
    calibration_t: Transitions | None  # None: the risk is fitted on train_t
    held_t: Transitions
    model: Model
    learner: CQL
    generator: torch.Generator
    step: int  # updates done (more than 0 when resumed)
    fold: list[int] | None  # a fold's held-out episodes (None: the configured split)


def _resume_settings(config: LearnConfig, fold: list[int] | None) -> dict:
    """What a resumed run must share with the one it continues; a fold's run, its held-out
    episodes too (another ``--folds``, or a changed dataset, holds out others)."""
    settings = checkpoint.resume_settings(config)
    return settings if fold is None else {**settings, "fold_episodes": sorted(fold)}


def _setup(
    dataset_dir: Path | str,
    out_dir: Path | str,
    config: LearnConfig,
    labels: Path | str | None,
    held: list[int] | None = None,
) -> _Run:
    """Split the episodes (``held``: a fold's scored episodes), build the transitions and
    the networks, and resume the training state when ``out/train_state`` holds one of
    the same settings."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    dataset = load_dataset(dataset_dir, labels=labels)
    train_ids, calibration_ids, held_ids = split_for(dataset, config, held)
    train_t, held_t = (
        build_transitions(
            dataset,
            config.horizon,
            observation_keys=config.observation_keys,
            action_key=config.action_key,
            episodes=ids,
        )
        for ids in (train_ids, held_ids)
    )
    calibration_t = None
    if calibration_ids:
        calibration_t = build_transitions(
            dataset,
            config.horizon,
            observation_keys=config.observation_keys,
            action_key=config.action_key,
            episodes=calibration_ids,
        )
    torch.manual_seed(config.seed)
    device = config.device
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError("LearnConfig.device is cuda, but CUDA is not available here")
    model = Model(
        obs_dim=train_t.observations.shape[1],
        act_dim=train_t.actions.shape[1],
        hidden=config.hidden,
        depth=config.depth,
        q_bound=config.q_bound,
        ensemble=config.ensemble,
        value=config.actor_objective == "awr",
        chunk_candidates=config.chunk_candidates if config.chunk_frames else 0,
    ).to(device)
    model.norm.fit(
        torch.as_tensor(train_t.observations, device=device),
        torch.as_tensor(train_t.actions, device=device),
    )
    learner = CQL(model, config)
    generator = torch.Generator(device=device).manual_seed(config.seed)
    state_dir, step = out / "train_state", 0
    if (state_dir / "state.json").exists():
        settings = _resume_settings(config, held)
        step = checkpoint.load_training_state(state_dir, learner, generator, settings)
    return _Run(
        out=out,
        dataset=dataset,
        labels=None if labels is None else Path(labels).resolve(),
        train_ids=train_ids,
        calibration_ids=calibration_ids,
        held_ids=held_ids,
        train_t=train_t,
        calibration_t=calibration_t,
        held_t=held_t,
        model=model,
        learner=learner,
        generator=generator,
        step=step,
        fold=None if held is None else sorted(held),
    )


def _loop(run: _Run, config: LearnConfig, progress: bool) -> None:
    """The updates from ``run.step`` to ``config.steps``: losses to ``losses.csv`` (and
    TensorBoard) every ``log_every``, the resumable state every ``save_every``."""
    data = _tensors(run.train_t, run.model, config)
    log_path, state_dir = run.out / "losses.csv", run.out / "train_state"
    settings = _resume_settings(config, run.fold)
    if run.step == 0 or not log_path.exists():
        with open(log_path, "w", newline="") as f:
            csv.writer(f).writerow(LOSS_COLUMNS)
    board = _tensorboard(run.out)
    bar = tqdm(total=config.steps, initial=run.step, desc="train", disable=not progress)
    n, device = len(run.train_t), config.device
    while run.step < config.steps:
        idx = torch.randint(n, (config.batch_size,), generator=run.generator, device=device)
        batch = {k: v[idx] for k, v in data.items()}
        critic_terms, actor_terms = run.learner.update(batch, run.generator)
        run.step += 1
        bar.update()
        if run.step % config.log_every == 0 or run.step == config.steps:
            row = [run.step, *asdict(critic_terms).values(), *asdict(actor_terms).values()]
            with open(log_path, "a", newline="") as f:
                csv.writer(f).writerow(row)
            bar.set_postfix(
                bellman=f"{critic_terms.bellman:.3f}", cons=f"{critic_terms.conservative:.2f}"
            )
            if board is not None:
                for name, value in zip(LOSS_COLUMNS[1:], row[1:], strict=True):
                    board.add_scalar(name, value, run.step)
        if run.step % config.save_every == 0 or run.step == config.steps:
            checkpoint.save_training_state(
                state_dir, run.learner, run.step, run.generator, settings
            )
    bar.close()
    if board is not None:
        board.close()


def _finish(run: _Run, dataset_dir: Path | str, config: LearnConfig) -> tuple[dict, HeldOutRisks]:
    """Calibrate on the training scores, save the checkpoint, score the held-out
    episodes and write ``metrics.json``; returns it, and the held-out risks."""
    model, train_t = run.model, run.train_t
    model.eval()
    calibration = calibrate(
        heldout.scores(model, train_t)["q"],
        train_t.rewards > 0,
        config.q_low_quantile,
        config.q_high_quantile,
        config.tau_quantile,
    )
    info = checkpoint.model_info(
        config,
        model.obs_dim,
        model.act_dim,
        dataset={
            "root": str(Path(dataset_dir).resolve()),
            "labels": None if run.labels is None else str(run.labels),
            "fingerprint": checkpoint.fingerprint([train_t.observations, train_t.actions]),
            "episodes": len(run.dataset.episodes),
            "train_episodes": run.train_ids,
            "calibration_episodes": run.calibration_ids,
            "heldout_episodes": run.held_ids,
            "scored_split": config.split,
            "fps": run.dataset.fps,
            "observation_keys": list(config.observation_keys),
            "action_key": config.action_key,
            "tasks": sorted({str(e.get("task", "")) for e in run.dataset.episodes}),
        },
    )
    checkpoint.save(run.out, model.cpu(), info, calibration)
    metrics, risk, predictions = heldout.evaluate(
        model,
        calibration,
        run.dataset,
        train=train_t,
        fit=train_t if run.calibration_t is None else run.calibration_t,
        held=run.held_t,
        config=config,
        out=run.out,
    )
    # The warning the assistance can render, beside the calibration it is built on.
    write_json(run.out / RISK_FILE, risk.to_dict())
    (run.out / "metrics.json").write_text(dumps(metrics, indent=2) + "\n")
    return metrics, predictions


def _train(
    dataset_dir: Path | str,
    out_dir: Path | str,
    config: LearnConfig,
    labels: Path | str | None,
    progress: bool,
    held: list[int] | None = None,
) -> tuple[dict, HeldOutRisks]:
    """One run; with ``held`` (a fold's episodes) the critic and its warning alone."""
    run = _setup(dataset_dir, out_dir, config, labels, held)
    _loop(run, config, progress)
    if held is not None:
        return _finish(run, dataset_dir, config)
    if run.model.chunk is not None:  # from its start on every run: it takes minutes
        train_chunk(run.model.chunk, run.model.norm, run.train_t, config, run.out)
    environment = run.dataset.features.get(ENVIRONMENT, {}).get("names") or []
    inputs = goal_inputs(config.observation_keys, environment)
    if config.goal_value_steps and inputs:
        train_goal_value(
            run.train_t,
            inputs,
            run.out,
            config.goal_value_steps,
            config.goal_value_hidden,
            config.goal_value_members,
            config.goal_value_radius,
            batch_size=config.batch_size,
            seed=config.seed,
        )
    if config.near_value_steps and inputs:
        train_near_value(run.dataset, run.train_t, inputs, run.out, config)
    return _finish(run, dataset_dir, config)


def _tensorboard(out: Path):
    if importlib.util.find_spec("tensorboard") is None:
        return None
    from torch.utils.tensorboard import SummaryWriter

    return SummaryWriter(str(out / "tensorboard"))
