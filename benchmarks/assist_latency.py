"""Assistance latency at batch 1: the policy tick and the servo tick, both arms.

The policy tick is the observation built from the leader/follower readings and object
features, the actor and both critics from the NumPy export (the default network size of
:class:`LearnConfig`), the score's normalisation, the intensity and the leader reference
mapping. The servo tick is the impedance law with its filter and limits. 10k calls each;
goals p99 <= 150 us (policy) and <= 15 us (servo). The default is ``ours``'s guidance: the
goal value's slope on ``peg_insert``'s object features (its forward and backward pass, two
Jacobians, the critic's score). Beside it, side by side: the station's direction (the
prior's mean), the actor's with 3x128 and 3x256 networks, the chunk direction (the chunk
critic ranking the operator's command, the prior's mean and 16 draws), the prior with the
features with memory, the critic's value gradient (twelve displaced states) and the
``model`` direction (13 candidates through a look-ahead model and the goal value). The last
two lines read ``policy tick p99 us: <n>`` and ``servo tick p99 us: <n>``, for the default.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import tempfile
import time
from dataclasses import replace

import numpy as np
import torch

from teleguide.arms import N_JOINTS, SIDES
from teleguide.assist.guidance import Guidance, GuidanceConfig
from teleguide.assist.model import AssistModel
from teleguide.data.history import HISTORY_KEYS, LiveObservation
from teleguide.data.schema import (
    action_slices,
    action_vector,
    observation_size,
)
from teleguide.learn import checkpoint
from teleguide.learn.calibration import Calibration
from teleguide.learn.config import LearnConfig
from teleguide.learn.export import GoalDynamics, GoalValue, NumpyModel, TakeoverMotion
from teleguide.learn.goal_value import goal_inputs
from teleguide.learn.networks import Model
from teleguide.sim.rollout import with_direction
from teleguide.sim.tasks import get_task

GRADIENT_TASK = "peg_insert"  # the value_gradient row's task: its object features


def _guidance(
    config: LearnConfig, env_dim: int, direction: str, gradient: str = "goal"
) -> tuple[Guidance, int]:
    """Guidance on an exported model of ``config``'s size (with its chunk direction when
    ``config.chunk_frames``) toward ``direction`` (``value_gradient`` of the ``gradient``
    value), and its weight bytes."""
    obs_dim, act_dim = observation_size(config.observation_keys, env_dim), 16
    torch.manual_seed(0)
    model = Model(
        obs_dim=obs_dim,
        act_dim=act_dim,
        hidden=config.hidden,
        depth=config.depth,
        q_bound=config.q_bound,
        chunk_candidates=config.chunk_candidates if config.chunk_frames else 0,
    )
    model.norm.fit(torch.randn(1000, obs_dim), torch.randn(1000, act_dim))
    with tempfile.TemporaryDirectory() as tmp:
        checkpoint.save(
            tmp,
            model,
            checkpoint.model_info(
                config,
                obs_dim,
                act_dim,
                dataset={"observation_keys": list(config.observation_keys)},
            ),
            Calibration(-10.0, 10.0, 0.5),
        )
        bundle = NumpyModel.load(tmp)
    assisting: AssistModel = bundle
    if direction not in ("value_gradient", "model", "intervention"):
        guidance_config = GuidanceConfig(direction=direction)  # type: ignore[arg-type]
    else:  # on the peg task's object features, with a goal value where gradient says so
        guidance_config = GuidanceConfig(
            direction=direction,  # type: ignore[arg-type]
            gradient_value=gradient,  # type: ignore[arg-type]
        )
        if gradient == "goal":
            names = get_task(GRADIENT_TASK).feature_names()
            inputs = goal_inputs(config.observation_keys, names)
            bundle.goal_value = _goal_value(inputs, config.goal_value_members)
            bundle.dynamics = _dynamics(inputs, config.dynamics_members)
            bundle.takeover = _takeover(inputs, config.goal_value_members)
        assisting = with_direction(bundle, get_task(GRADIENT_TASK), guidance_config)
    guidance = Guidance(
        assisting, guidance_config, action_slices(), {s: np.ones(N_JOINTS) for s in SIDES}
    )
    return guidance, 4 * sum(p.numel() for p in model.parameters())


def _goal_value(inputs: list[int], members: int, hidden: int = 64) -> GoalValue:
    """A goal value of the default size with random weights (its cost is its size's)."""
    rng = np.random.default_rng(1)
    w = {"mean": np.zeros(len(inputs)), "std": np.full(len(inputs), 0.05)}
    for m in range(members):
        for i, (n_in, n_out) in zip(
            (0, 2, 4), ((len(inputs), hidden), (hidden, hidden), (hidden, 1)), strict=True
        ):
            w[f"net{m}.{i}.weight"] = rng.normal(size=(n_out, n_in)) / np.sqrt(n_in)
            w[f"net{m}.{i}.bias"] = np.zeros(n_out)
    return GoalValue(w, inputs)


def _dynamics(inputs: list[int], members: int, hidden: int = 64) -> GoalDynamics:
    """A look-ahead model of the default size with random weights."""
    rng = np.random.default_rng(2)
    n = len(inputs)
    w = {
        "x_mean": np.zeros(n),
        "x_std": np.full(n, 0.05),
        "delta_std": np.full(n, 0.01),
        "residual_std": np.full(n, 0.001),
    }
    for m in range(members):
        for i, (n_in, n_out) in zip(
            (0, 2, 4), ((2 * n, hidden), (hidden, hidden), (hidden, n)), strict=True
        ):
            w[f"net{m}.{i}.weight"] = rng.normal(size=(n_out, n_in)) / np.sqrt(n_in)
            w[f"net{m}.{i}.bias"] = np.zeros(n_out)
    return GoalDynamics(w, inputs, 3, 0.12)


def _takeover(inputs: list[int], members: int, hidden: int = 64) -> TakeoverMotion:
    """A takeover model of the default size with random weights."""
    rng = np.random.default_rng(3)
    n = len(inputs)
    w = {"x_mean": np.zeros(n), "x_std": np.full(n, 0.01), "velocity_std": np.full(n, 0.01)}
    for prefix in ("net", "operators"):  # the expert's fit and the operators'
        for m in range(members):
            for i, (n_in, n_out) in zip(
                (0, 2, 4), ((n, hidden), (hidden, hidden), (hidden, n)), strict=True
            ):
                w[f"{prefix}{m}.{i}.weight"] = rng.normal(size=(n_out, n_in)) / np.sqrt(n_in)
                w[f"{prefix}{m}.{i}.bias"] = np.zeros(n_out)
    return TakeoverMotion(w, inputs)


def _time(calls: int, *ticks) -> list[np.ndarray]:
    """Seconds per call of each of ``ticks``, called in turn ``calls`` times (so each
    finds the caches as the others left them, as in the loop)."""
    for _ in range(200):  # warm-up
        for tick in ticks:
            tick()
    out = np.empty((len(ticks), calls))
    for i in range(calls):
        for k, tick in enumerate(ticks):
            start = time.perf_counter()
            tick()
            out[k, i] = time.perf_counter() - start
    return list(out)


def main(calls: int = 10_000) -> None:
    default = LearnConfig()
    rng = np.random.default_rng(0)
    leader = {
        f"{s}_{k}": rng.normal(size=n)
        for s in SIDES
        for k, n in (("joint.pos", 7), ("joint.vel", 7), ("gripper.pos", 1))
    }
    follower = {
        f"{s}_{k}": rng.normal(size=n)
        for s in SIDES
        for k, n in (("joint.pos", 7), ("joint.vel", 7), ("gripper.pos", 1), ("joint.tau_ext", 7))
    }
    command = {
        f"{s}_{k}": rng.normal(size=n)
        for s in SIDES
        for k, n in (("joint.vel", 7), ("gripper.pos", 1))
    }
    gradient_dim = len(get_task(GRADIENT_TASK).feature_names())
    dq = {s: rng.normal(size=7) * 0.1 for s in SIDES}
    ticks = {}
    # name -> (network size, direction, value_gradient's value, object features); "default"
    # is GuidanceConfig()'s, ours's: the goal value's slope on the peg's object features.
    sizes = {
        "default": (LearnConfig(chunk_frames=0), "value_gradient", "goal", gradient_dim),
        # The station's (no object poses): the behaviour prior's mean.
        "prior": (default, "prior", "", 14),
        "chunk": (default, "chunk", "", 14),
        "actor": (LearnConfig(chunk_frames=0), "actor", "", 14),
        "3x256": (LearnConfig(hidden=256, depth=3, chunk_frames=0), "actor", "", 14),
        # The prior and the features with memory, updated at every tick.
        "memory": (
            replace(default, observation_keys=(*default.observation_keys, *HISTORY_KEYS)),
            "prior",
            "",
            14,
        ),
        # Twelve displaced states through both critics, and two Jacobians, per tick.
        "value_gradient_q": (LearnConfig(chunk_frames=0), "value_gradient", "q", gradient_dim),
        # The look-ahead: 13 candidates through the look-ahead model and the goal value.
        "model": (LearnConfig(chunk_frames=0), "model", "goal", gradient_dim),
        # The takeover model's velocity against the operator's, mapped to the tools.
        "intervention": (LearnConfig(chunk_frames=0), "intervention", "goal", gradient_dim),
    }
    for name, (config, direction, gradient, env_dim) in sizes.items():
        guidance, weight_bytes = _guidance(config, env_dim, direction, gradient or "goal")
        environment = rng.normal(size=env_dim)

        observe = LiveObservation(guidance.model.observation_keys)  # as a session does

        def policy_tick(guidance=guidance, observe=observe, environment=environment):
            obs = observe(time.perf_counter(), leader, follower, environment)
            guidance.policy_tick(0.0, obs, action_vector(command))

        def servo_tick(guidance=guidance):
            guidance.servo_tick(0.0, dq)

        policy, servo_times = _time(calls, policy_tick, servo_tick)
        ticks[name] = (policy, weight_bytes, config, direction)
        if name == "default":
            servo = servo_times
        assert guidance.faults == 0
    # The machine's own jitter: a pure-Python spin of the station's policy tick's median
    # length has no memory traffic, so its tail is interruptions alone.
    spin_us = float(np.median(ticks["prior"][0]) * 1e6)

    def spin():
        end = time.perf_counter() + spin_us * 1e-6
        while time.perf_counter() < end:
            pass

    rows = [
        (f"policy tick ({name}), {c.depth}x{c.hidden} networks, {d} ({b / 1e6:.2f} MB)", v)
        for name, (v, b, c, d) in ticks.items()
    ]
    rows += [("servo tick", servo), (f"spin reference ({spin_us:.0f} us)", _time(calls, spin)[0])]
    for name, values in rows:
        p50, p99 = np.percentile(values * 1e6, [50, 99])
        print(f"{name}: p50 {p50:.1f} us, p99 {p99:.1f} us over {calls} calls")
    p99 = {name: np.percentile(v[0] * 1e6, 99) for name, v in ticks.items()}
    print(f"policy tick p99, 3x256 over 3x128 (actor): {p99['3x256'] / p99['actor']:.2f}x")
    draws = default.chunk_candidates
    print(f"policy tick p99, chunk direction ({draws} draws): {p99['chunk']:.1f} us")
    print(f"policy tick p99, with the features with memory: {p99['memory']:.1f} us")
    print(f"policy tick p99, the station's (the prior's mean): {p99['prior']:.1f} us")
    print(f"policy tick p99, value_gradient of Q~: {p99['value_gradient_q']:.1f} us")
    print(f"policy tick p99, the model direction (look-ahead): {p99['model']:.1f} us")
    print(f"policy tick p99, the intervention direction: {p99['intervention']:.1f} us")
    print("goals: policy tick p99 <= 150 us, servo tick p99 <= 15 us")
    print(f"policy tick p99 us: {p99['default']:.1f}")
    print(f"servo tick p99 us: {np.percentile(servo * 1e6, 99):.1f}")


if __name__ == "__main__":
    main()
