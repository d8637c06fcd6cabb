"""Every hyper-parameter of offline learning (Algorithm 1), in one place."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from teleguide.errors import ConfigError

# The chunk direction's behaviour prior keeps sigma(s) in this range, box units (the box's
# half-width is 1): a prior that collapses onto its mean proposes nothing to rank, and one
# wider than the box proposes only its edges.
PRIOR_STD_RANGE = (0.01, 1.0)


@dataclass(frozen=True)
class LearnConfig:
    """Critic, actor, calibration and training-loop settings."""

    # Networks.
    # Units per hidden layer. 128, not 256: the assistance evaluates the actor and both
    # critics every policy tick, and 3x128 weights (0.5 MB) stay in a core's L2 where
    # 3x256 (1.8 MB) do not; held-out failure prediction is about the same
    # (docs/results/warning.md).
    hidden: int = 128
    depth: int = 3  # hidden layers per MLP (critic trunks and actor)
    # Bellman target y = r + gamma * Q_target(s', a'_data). With r = +-1 at every step,
    # |Q| <= 1 / (1 - gamma); 0.95 looks about 20 frames (0.8 s at 25 fps) ahead.
    gamma: float = 0.95
    # Conservative term alpha * (logsumexp_a Q(s, a) - Q(s, a_data)).
    alpha: float = 1.0
    n_uniform: int = 10  # actions drawn uniformly over the action box, per state
    n_perturbed: int = 10  # data actions plus Gaussian noise, per state
    perturb_std: float = 0.3  # noise, in normalised action units (box half-width = 1)
    # Auxiliary failure head: BCE on y^(H) with weight lambda_fail.
    lambda_fail: float = 1.0
    horizon: int = 25  # H, frames (1 s at 25 fps)
    # Failure ensemble (networks.FailureEnsemble): this many more failure classifiers on
    # trunks of their own, each trained with the same BCE on a bootstrap resample of the
    # episodes; their mean is the "ensemble" risk and their spread its uncertainty. 0: none.
    ensemble: int = 0
    # Target networks: a hard copy every target_period updates, or Polyak averaging
    # with rate polyak when it is > 0.
    target_period: int = 500
    polyak: float = 0.0
    critic_lr: float = 3e-4
    # Actor: -Q(s, pi(s)) / mean|Q| + lambda_anchor ||pi(s) - a_tele||^2 + beta ||pi(s)||^2,
    # actions in normalised units; dividing Q by its batch mean magnitude makes the
    # anchor weight mean the same on every task. 0.3, chosen on validation operators: guided
    # by its actor, more peg insertions succeeded than with 1 or 0.1 (docs/results/assistance.md).
    actor_lr: float = 1e-4
    lambda_anchor: float = 0.3
    beta: float = 1e-3
    # The actor's objective, the direction the assistance renders: "q", the paper's (above),
    # or "awr", advantage-weighted regression on the data actions (IQL's extraction:
    # Kostrikov et al. 2022): ||pi(s) - u||^2 weighted by min(exp(A / awr_temperature),
    # awr_max_weight) over the batch's mean weight, A = min(Q1, Q2)(s, u) - V(s), with V(s)
    # fitted to the target critic's Q(s, u) by expectile regression at awr_expectile. It
    # never asks the critic about actions off the data, where the conservative term pushes
    # the values down and the "q" actor learnt no corrective direction (docs/results/assistance.md).
    actor_objective: Literal["q", "awr"] = "q"
    awr_temperature: float = 1.0  # Q units (rewards +-1 per frame): A of +1 weighs e times more
    awr_max_weight: float = 20.0  # caps exp(A / T), so that a few frames cannot take the batch
    awr_expectile: float = 0.7  # V's expectile of Q(s, u) over the data's actions (0.5: mean)
    # The chunk direction (learn/chunk.py), trained after the critic and actor and beside
    # them, so that one checkpoint holds the paper's actor and this: a success critic over
    # the mean command of the next chunk_frames frames (10: 0.4 s at 25 fps, the middle of
    # the 0.2-0.6 s a corrective manoeuvre takes), fitted to the episodes' outcomes, and a
    # Gaussian behaviour prior of those chunk actions fitted to all the training data; at
    # run time the critic picks the best of the operator's command, the prior's mean and
    # chunk_candidates draws from it (GuidanceConfig.direction "chunk"; "prior", the
    # default assistance's, takes the prior's mean). 0: none (a model for the actor only).
    chunk_frames: int = 10
    chunk_candidates: int = 16
    chunk_steps: int = 4000  # updates of the chunk critic and prior, batch_size each
    chunk_lr: float = 3e-4
    # The goal value (learn/goal_value.py), trained after the critic and actor: the episode's
    # success from the goal-frame positions alone (<part>@<goal>.x/y/z among the object
    # features), for the value_gradient direction (GuidanceConfig.gradient_value "goal"):
    # goal_value_members MLPs of 2 x goal_value_hidden SiLU units, goal_value_steps updates each, on
    # the frames with a part within goal_value_radius (m) of its goal. 0 steps, or a dataset
    # without goal frames: none.
    goal_value_steps: int = 3000
    goal_value_hidden: int = 64
    goal_value_members: int = 5
    goal_value_radius: float = 0.15
    # The near-term goal value (learn/goal_value.py), trained after the goal value on its
    # frames, with its members and width: the probability of no failure within
    # near_value_horizon frames (50: 2 s at 25 fps) from the same goal-frame positions, in
    # units of near_value_scale (m), near_value_steps updates each; what holds a misaligned
    # part back (GuidanceConfig.hold_back_value "near"). 0 steps: none.
    near_value_steps: int = 3000
    near_value_horizon: int = 50
    near_value_scale: float = 0.01
    # The look-ahead model (learn/dynamics.py), for the "model" direction: where the
    # goal-frame positions will be dynamics_frames frames on, from where they are and
    # where the commanded tool motion would carry the held parts rigidly (the arms'
    # kinematics), as dynamics_members MLPs of 2 x dynamics_hidden SiLU units fitting
    # what contact and slip change, dynamics_steps updates each, on the goal value's
    # frames. Fitted after the checkpoint is written, on the simulated platform's
    # geometry (teleguide train; 0 steps: none, the default). 3 frames (0.12 s), not 10:
    # on peg's held-out frames the direction's agreement with the oracle fell from +0.53
    # at 3 to +0.17 at 10 (docs/results/directions.md).
    dynamics_steps: int = 0
    dynamics_frames: int = 3
    dynamics_hidden: int = 64
    dynamics_members: int = 5
    # The takeover model (learn/intervention.py), for the "intervention" direction: the
    # velocity of the goal-frame positions under the command of the expert who took the
    # leaders over, fitted on a dataset that records interventions (collect --intervene),
    # after the checkpoint is written, with the goal value's members and width,
    # takeover_steps updates each, its frames weighted by takeover_weighting: "iwr" (every
    # frame, the takeover frames weighing as much as all the others together) or
    # "hg_dagger" (the takeover frames alone); and the operators' own, on the other
    # frames. A dataset without interventions, or 0 steps: none. "iwr", chosen on fresh
    # validation frames: its field agreed with the oracle at +0.82 on peg and +0.83 on cup
    # (across), the takeover frames' alone at +0.40 and +0.60 (about a fifth of the frames
    # near a goal, a noisier fit; docs/results/interventions.md).
    takeover_steps: int = 3000
    takeover_weighting: Literal["iwr", "hg_dagger"] = "iwr"
    # Calibration: Q_min, Q_max at robust quantiles of Q(s, a_data) over the training
    # set; tau at a low quantile of the normalised score over successful trajectories.
    q_low_quantile: float = 0.02
    q_high_quantile: float = 0.98
    tau_quantile: float = 0.05
    # The failure warning (learn/risk.py): which risk, its low-pass time constant (s),
    # whether Q-trunk disagreement beyond the training data's raises it, and the share of
    # training successes allowed a warning longer than 0.5 s, which sets its threshold.
    # "combined" is chosen before any measurement: it contains the other two.
    risk: Literal["q", "aux", "combined", "either"] = "combined"
    risk_uncertainty: bool = False
    risk_smoothing_s: float = 0.2
    false_alarm_target: float = 0.10
    # A seeded share of the training episodes (each outcome alike) that the critic never
    # trains on: the risk's combination and its threshold are fitted on them. On the
    # critic's own episodes the threshold met 10% but gave 12-18% on new ones: the critic
    # had learnt its training successes as safe (docs/results/warning.md). 0: fit on the critic's.
    calibration_fraction: float = 0.2
    # Episodes held out for the metrics: a seeded share of each outcome, or (when set)
    # every episode of one operator skill, to measure a shift in the population.
    heldout_skill: str | None = None
    # "heldout": score on the held-out episodes (the figures to report, once).
    # "validation": leave the held-out episodes out altogether and score on a seeded split
    # of the training episodes, for choosing settings without looking at the held-out ones.
    split: Literal["heldout", "validation"] = "heldout"
    # Cross-validated warning figures (teleguide.learn.folds): with K > 1, K more critics,
    # each trained without one fold of the episodes (stratified by outcome and skill), score
    # their fold; metrics.json gains the pooled figures over every episode with bootstrap
    # intervals ("cross_validated"). The checkpoint itself is the single split's, as with 1.
    folds: int = 1
    # Data: the features that make the observation (side by side, in this order) and the
    # action. A dataset recorded elsewhere may have no environment state: then
    # ``--observation-keys observation.state``.
    # The followers' contact torques are in by default: a jam, a push that displaces an
    # object or an e-stop is a force event before it is a pose, and every failure
    # prediction measured improved with them (docs/results/warning.md). Two features with memory
    # may join them, computed from the recorded frames (teleguide.data.history):
    # observation.elapsed (seconds since the start) and observation.contact_load (|tau_ext|
    # low-passed); measured on validation splits, they did not improve the warning.
    observation_keys: tuple[str, ...] = (
        "observation.state",
        "observation.environment_state",
        "observation.contact_torque",
    )
    action_key: str = "action"
    # Training loop.
    batch_size: int = 256
    steps: int = 20_000
    log_every: int = 100  # updates between loss rows in losses.csv
    save_every: int = 2_000  # updates between resumable checkpoints
    heldout_fraction: float = 0.2  # episodes held out for the metrics, by seeded split
    seed: int = 0
    device: str = "cpu"  # "cuda" when available and asked for
    bf16: bool = False  # bfloat16 autocast of the updates (calibration stays float32)

    def __post_init__(self) -> None:
        def need(ok: bool, field: str, rule: str) -> None:
            if not ok:
                raise ConfigError(f"LearnConfig.{field} must be {rule}; got {getattr(self, field)}")

        need(0.0 < self.gamma < 1.0, "gamma", "in (0, 1)")
        for name in ("hidden", "depth", "batch_size", "horizon", "steps", "log_every"):
            need(getattr(self, name) >= 1, name, ">= 1")
        need(self.ensemble >= 0, "ensemble", ">= 0")
        for name in ("alpha", "lambda_fail", "lambda_anchor", "beta", "perturb_std"):
            need(getattr(self, name) >= 0, name, ">= 0")
        need(
            self.n_uniform >= 0 and self.n_uniform + self.n_perturbed >= 1,
            "n_uniform",
            ">= 0, with n_uniform + n_perturbed >= 1 (the log-sum-exp needs a sample)",
        )
        need(self.n_perturbed >= 0, "n_perturbed", ">= 0")
        need(0.0 <= self.polyak < 1.0, "polyak", "in [0, 1)")
        need(0.0 < self.heldout_fraction < 1.0, "heldout_fraction", "in (0, 1)")
        for name in ("target_period", "save_every"):
            need(getattr(self, name) >= 1, name, ">= 1")
        for name in ("critic_lr", "actor_lr"):
            need(getattr(self, name) > 0, name, "> 0")
        for name in ("q_low_quantile", "q_high_quantile", "tau_quantile"):
            need(0.0 <= getattr(self, name) <= 1.0, name, "in [0, 1]")
        need(self.q_low_quantile < self.q_high_quantile, "q_low_quantile", "< q_high_quantile")
        need(self.seed >= 0, "seed", ">= 0")
        need(self.device.split(":")[0] in ("cpu", "cuda"), "device", "cpu, cuda or cuda:N")
        need(len(self.observation_keys) > 0, "observation_keys", "at least one feature")
        need(self.risk in ("q", "aux", "combined", "either"), "risk", "q, aux, combined or either")
        need(self.risk_smoothing_s >= 0, "risk_smoothing_s", ">= 0")
        need(0.0 <= self.false_alarm_target < 1.0, "false_alarm_target", "in [0, 1)")
        need(0.0 <= self.calibration_fraction < 1.0, "calibration_fraction", "in [0, 1)")
        need(self.split in ("heldout", "validation"), "split", "heldout or validation")
        need(self.folds >= 1, "folds", ">= 1 (1: the single held-out split alone)")
        need(
            self.folds == 1 or self.split == "heldout",
            "folds",
            "1 with split 'validation' (the folds hold out every episode, the held-out ones too)",
        )
        need(
            self.folds == 1 or self.heldout_skill is None,
            "folds",
            "1 with heldout_skill (the folds are stratified over every skill)",
        )
        need(self.actor_objective in ("q", "awr"), "actor_objective", "q or awr")
        need(self.awr_temperature > 0, "awr_temperature", "> 0")
        need(self.awr_max_weight >= 1, "awr_max_weight", ">= 1")
        need(0.0 < self.awr_expectile < 1.0, "awr_expectile", "in (0, 1)")
        need(self.chunk_frames >= 0, "chunk_frames", ">= 0 (0: no chunk direction)")
        for name in ("chunk_candidates", "chunk_steps"):
            need(getattr(self, name) >= 1, name, ">= 1")
        need(self.chunk_lr > 0, "chunk_lr", "> 0")
        need(self.goal_value_steps >= 0, "goal_value_steps", ">= 0 (0: no goal value)")
        need(self.goal_value_hidden >= 1, "goal_value_hidden", ">= 1")
        need(self.goal_value_members >= 1, "goal_value_members", ">= 1")
        need(self.goal_value_radius > 0, "goal_value_radius", "> 0 m")
        need(self.near_value_steps >= 0, "near_value_steps", ">= 0 (0: no near-term value)")
        need(self.near_value_horizon >= 1, "near_value_horizon", ">= 1 frame")
        need(self.near_value_scale > 0, "near_value_scale", "> 0 m")
        need(self.dynamics_steps >= 0, "dynamics_steps", ">= 0 (0: no look-ahead model)")
        for name in ("dynamics_frames", "dynamics_hidden", "dynamics_members"):
            need(getattr(self, name) >= 1, name, ">= 1")
        need(self.takeover_steps >= 0, "takeover_steps", ">= 0 (0: no takeover model)")
        need(
            self.takeover_weighting in ("iwr", "hg_dagger"),
            "takeover_weighting",
            "iwr or hg_dagger",
        )

    @property
    def q_bound(self) -> float:
        """``1 / (1 - gamma)``: no return of +-1 rewards exceeds it."""
        return 1.0 / (1.0 - self.gamma)
