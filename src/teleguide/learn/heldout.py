"""Warning quality on held-out episodes: every risk choice, and the two references any
reviewer asks for (a score from time alone, a logistic classifier of ``y^(H)`` on
``(s, a)``), scored with every metric of :mod:`teleguide.learn.metrics` on the same split.

Every risk, the references included, is smoothed the same way and gets its alarm
threshold from the successes of the *calibration* episodes (training episodes the critic
never saw), at the configured false-alarm rate; nothing is fitted on the held-out ones.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Literal

import numpy as np
import torch

from teleguide.data.reader import Dataset
from teleguide.data.transitions import Transitions
from teleguide.learn.calibration import Calibration
from teleguide.learn.config import LearnConfig
from teleguide.learn.folds import HeldOutRisks
from teleguide.learn.metrics import (
    frame_auroc,
    plot_scores,
    threshold_for_false_alarms,
    warning_quality,
)
from teleguide.learn.networks import Model
from teleguide.learn.risk import UNCERTAINTY_QUANTILE, Risk, fit_combination


def scores(model: Model, t: Transitions, batch: int = 8192) -> dict[str, np.ndarray]:
    """At every transition: ``q`` = ``min(Q1, Q2)``, ``p`` the failure head's probability
    and ``spread`` = ``|Q1 - Q2|``; with a failure ensemble also ``p_ensemble`` (the
    members' mean probability) and ``ensemble_spread`` (their logits' standard deviation)."""
    device = next(model.parameters()).device
    ensemble = model.critic.ensemble is not None
    keys = ["q", "p", "spread"] + (["p_ensemble", "ensemble_spread"] if ensemble else [])
    out: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    for i in range(0, len(t), batch):
        s = torch.as_tensor(t.observations[i : i + batch], device=device)
        a = torch.as_tensor(t.actions[i : i + batch], device=device)
        q1, q2, p = model.heads(s, a)
        out["q"].append(torch.minimum(q1, q2).cpu().numpy())
        out["p"].append(p.cpu().numpy())
        out["spread"].append((q1 - q2).abs().cpu().numpy())
        if ensemble:
            members = model.member_probabilities(s, a).double().clamp(1e-6, 1 - 1e-6)
            out["p_ensemble"].append(members.mean(0).cpu().numpy())
            out["ensemble_spread"].append(torch.logit(members).std(0).cpu().numpy())
    return {k: np.concatenate(v) for k, v in out.items()}


def risk_inputs(
    risk: Risk, s: dict[str, np.ndarray], calibration: Calibration
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What :meth:`Risk.raw` reads, from :func:`scores`: ``Q~``, the failure probability
    and the disagreement, each from the source the risk names."""
    p = s["p_ensemble"] if risk.failure == "ensemble" else s["p"]
    if risk.disagreement == "ensemble":
        disagreement = s["ensemble_spread"]
    else:
        disagreement = s["spread"] / max(calibration.q_max - calibration.q_min, 1e-6)
    return calibration.normalise(s["q"]), p, disagreement


def logistic_reference(
    train: Transitions, fit: Transitions, held: Transitions, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """A logistic-regression classifier of y^(H) on (s, a), trained on ``train``: its
    risk on ``fit`` (where its threshold is set) and on the held-out episodes."""
    x = np.concatenate([train.observations, train.actions], 1).astype(np.float64)
    mean, std = x.mean(0), x.std(0) + 1e-6
    g = torch.Generator().manual_seed(seed)
    xt = torch.as_tensor((x - mean) / std, dtype=torch.float32)
    yt = torch.as_tensor(train.failure_soon)
    w = torch.zeros(xt.shape[1], requires_grad=True)
    b = torch.zeros(1, requires_grad=True)
    opt = torch.optim.Adam([w, b], lr=0.05)
    for _ in range(300):
        idx = torch.randint(len(xt), (min(4096, len(xt)),), generator=g)
        loss = torch.nn.functional.binary_cross_entropy_with_logits(xt[idx] @ w + b, yt[idx])
        loss = loss + 1e-3 * w.pow(2).sum()
        opt.zero_grad()
        loss.backward()
        opt.step()

    def risk(t: Transitions) -> np.ndarray:
        z = np.concatenate([t.observations, t.actions], 1)
        x = torch.as_tensor((z - mean) / std, dtype=torch.float32)
        with torch.no_grad():
            return torch.sigmoid(x @ w + b).numpy()

    return risk(fit), risk(held)


def per_episode(t: Transitions, values: np.ndarray) -> list[np.ndarray]:
    """``values`` (one per transition) cut into episodes, in episode order."""
    return [values[t.episode_index == e] for e in np.unique(t.episode_index)]


def failure_frames(dataset: Dataset, t: Transitions) -> list[int | None]:
    """Each episode's failure frame (None for a success), in episode order."""
    episodes, lengths = np.unique(t.episode_index, return_counts=True)
    return [
        dataset.labels[int(e)].failure_at(int(n)) for e, n in zip(episodes, lengths, strict=True)
    ]


def fit_risks(
    calibration: Calibration,
    fit_scores: dict[str, np.ndarray],
    fit: Transitions,
    config: LearnConfig,
) -> dict[str, Risk]:
    """Every risk choice, fitted on the transitions ``fit`` (without thresholds yet): ``q``,
    ``aux`` and ``combined`` on the failure head, ``aux_ensemble`` and ``combined_ensemble``
    on the ensemble when there is one, and each of them ``_uncertain``."""
    base = Risk(name="q", smoothing_s=config.risk_smoothing_s)
    sources: list[Literal["head", "ensemble"]] = ["head"]
    if "p_ensemble" in fit_scores:
        sources.append("ensemble")
    risks = {"q": base}
    for source in sources:
        suffix = "" if source == "head" else "_ensemble"
        p_key = "p" if source == "head" else "p_ensemble"
        q_norm = calibration.normalise(fit_scores["q"])
        weights = fit_combination(q_norm, fit_scores[p_key], fit.failure_soon)
        risks[f"aux{suffix}"] = replace(base, name="aux", failure=source)
        risks[f"combined{suffix}"] = replace(base, name="combined", failure=source, weights=weights)
    # Far from the data: the ensemble's spread when there is one, else the Q trunks'.
    disagreement: Literal["q_trunks", "ensemble"] = (
        "ensemble" if "ensemble" in sources else "q_trunks"
    )
    probe = replace(base, disagreement=disagreement)
    spread = risk_inputs(probe, fit_scores, calibration)[2]
    reference = float(np.quantile(spread, UNCERTAINTY_QUANTILE))
    uncertain = {
        f"{k}_uncertain": replace(r, uncertainty_ref=reference, disagreement=disagreement)
        for k, r in risks.items()
    }
    return {**risks, **uncertain}


def chosen_risk(config: LearnConfig) -> str:
    """The name, among :func:`fit_risks`', of the risk ``config`` asks for."""
    ensemble = "_ensemble" if config.ensemble and config.risk != "q" else ""
    return config.risk + ensemble + ("_uncertain" if config.risk_uncertainty else "")


def evaluate(
    model: Model,
    calibration: Calibration,
    dataset: Dataset,
    *,
    train: Transitions,
    fit: Transitions,
    held: Transitions,
    config: LearnConfig,
    out: Path | None = None,
) -> tuple[dict, Risk, HeldOutRisks]:
    """Held-out warning quality of every risk and reference; returns ``metrics.json``'s
    content, the configured risk with its threshold, and the held-out risks of it and of
    both references (what cross-validation pools). ``train`` is what the critic trained
    on (the logistic reference trains on it too); every risk's combination and threshold
    are fitted on ``fit`` (the calibration episodes, or ``train``)."""
    fps, horizon = dataset.fps, config.horizon
    frames = failure_frames(dataset, held)
    fit_scores, held_scores = scores(model, fit), scores(model, held)
    fit_success = [bool(r[0] > 0) for r in per_episode(fit, fit.rewards)]

    held_risks: dict[str, tuple[list[np.ndarray], float]] = {}

    def quality(fit_raw: np.ndarray, held_raw: np.ndarray, smoothing: Risk, name: str):
        """Smooth both, set the threshold on the fitting successes, score held-out."""
        fit_risk = [smoothing.smooth(r, fps) for r in per_episode(fit, fit_raw)]
        held_risk = [smoothing.smooth(r, fps) for r in per_episode(held, held_raw)]
        wins = [r for r, ok in zip(fit_risk, fit_success, strict=True) if ok]
        threshold = threshold_for_false_alarms(wins, config.false_alarm_target, fps)
        held_risks[name] = held_risk, threshold
        return warning_quality(held_risk, frames, threshold, horizon, fps), threshold

    # The combination needs frames of both kinds; a small dataset's calibration
    # episodes may hold no failure, and then it is fitted on the critic's episodes.
    if 0 < int(fit.failure_soon.sum()) < len(fit):
        risks = fit_risks(calibration, fit_scores, fit, config)
    else:
        risks = fit_risks(calibration, scores(model, train), train, config)
    qualities, fitted = {}, {}

    def score_risk(name: str, risk: Risk) -> None:
        fit_raw = risk.raw(*risk_inputs(risk, fit_scores, calibration))
        held_raw = risk.raw(*risk_inputs(risk, held_scores, calibration))
        q, threshold = quality(fit_raw, held_raw, risk, name)
        qualities[name], fitted[name] = q, replace(risk, threshold=threshold)

    for name, risk in risks.items():
        score_risk(name, risk)
    # "either" scales 1 - Q~ and p^(H) by the thresholds just set for each alone.
    for name, risk in list(risks.items()):
        if risk.name == "aux":
            aux = fitted[name.replace("_uncertain", "")]
            scales = (0.0, 1.0 / max(fitted["q"].threshold, 1e-9), 1.0 / max(aux.threshold, 1e-9))
            score_risk(name.replace("aux", "either"), replace(risk, name="either", weights=scales))
    smoothing = risks["q"]
    references = {
        "time_alone": quality(
            fit.frame_index / fps, held.frame_index / fps, smoothing, "ref:time_alone"
        )[0],
        "logistic": quality(
            *logistic_reference(train, fit, held, config.seed), smoothing, "ref:logistic"
        )[0],
    }
    chosen_name = chosen_risk(config)
    chosen = qualities[chosen_name]
    held_q = calibration.normalise(held_scores["q"])
    metrics = {
        "auroc_q": frame_auroc(per_episode(held, 1.0 - held_q), frames, horizon),
        "auroc_aux": frame_auroc(per_episode(held, held_scores["p"]), frames, horizon),
        "risk": chosen_name,
        "time_matched_auroc": chosen.time_matched_auroc,
        "early_auroc_0_5s": chosen.early_auroc_0_5s,
        "early_auroc_1s": chosen.early_auroc_1s,
        "lead_time_median_s": chosen.lead_time_median_s,
        "false_alarm_rate": chosen.false_alarm_rate,
        "heldout_episodes": len(frames),
        "heldout_failures": sum(f is not None for f in frames),
        "aux_head": qualities["aux"].to_dict(),
        "risks": {name: q.to_dict() for name, q in qualities.items()},
        "references": {name: q.to_dict() for name, q in references.items()},
        "horizon_frames": horizon,
        "fps": fps,
    }
    if out is not None:
        q_norm = per_episode(held, held_q)
        plot_scores(q_norm, frames, calibration.tau, fps, out / "scores.png")
    sources = {"chosen": chosen_name, "time_alone": "ref:time_alone", "logistic": "ref:logistic"}
    predictions = HeldOutRisks(
        episodes=[int(e) for e in np.unique(held.episode_index)],
        failure_frames=frames,
        risks={k: held_risks[v][0] for k, v in sources.items()},
        thresholds={k: np.full(len(frames), held_risks[v][1]) for k, v in sources.items()},
    )
    return metrics, fitted[chosen_name], predictions
