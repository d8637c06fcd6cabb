"""Assistance latency at batch 1: the policy tick and the servo tick, both arms.

The policy tick is the observation built from the leader/follower readings and object
features, the actor and both critics from the NumPy export (the default network size of
:class:`LearnConfig`), the score's normalisation, the intensity and the leader reference
mapping. The servo tick is the impedance law with its filter and limits. 10k calls each;
goals p99 <= 150 us (policy) and <= 15 us (servo). The policy tick is also timed with
3x256 networks, with the actor's direction, with the chunk direction (the chunk critic
ranking the operator's command, the prior's mean and 16 draws) and with the value-gradient
direction (twelve displaced states, on ``peg_insert``'s object features) beside the
default (the prior's mean), side by side. The last two lines read ``policy tick p99 us:
<n>`` and ``servo tick p99 us: <n>``, for the default networks.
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
from teleguide.learn.export import GoalValue, NumpyModel
from teleguide.learn.goal_value import goal_inputs
from teleguide.learn.networks import Model
from teleguide.sim.rollout import with_direction
from teleguide.sim.tasks import get_task

GRADIENT_TASK = "peg_insert"  # the value_gradient row's task: its object features


def _guidance(config: LearnConfig, env_dim: int, direction: str) -> tuple[Guidance, int]:
    """Guidance on an exported model of ``config``'s size (with its chunk direction when
    ``config.chunk_frames``) toward ``direction``, and its weight bytes."""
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
    if direction not in ("value_gradient", "value_gradient_goal"):
        guidance_config = GuidanceConfig(direction=direction)  # type: ignore[arg-type]
    else:  # on the peg task's object features
        guidance_config = GuidanceConfig(direction="value_gradient")
        if direction == "value_gradient_goal":
            names = get_task(GRADIENT_TASK).feature_names()
            inputs = goal_inputs(config.observation_keys, names)
            bundle.goal_value = _goal_value(inputs, config.goal_value_members)
            guidance_config = replace(guidance_config, gradient_value="goal")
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
    # name -> (network size, direction, object features); "default" is GuidanceConfig()'s
    # direction.
    sizes = {
        "default": (default, GuidanceConfig().direction, 14),
        "chunk": (default, "chunk", 14),
        "actor": (LearnConfig(chunk_frames=0), "actor", 14),
        "3x256": (LearnConfig(hidden=256, depth=3, chunk_frames=0), "actor", 14),
        # The default observation and the features with memory, updated at every tick.
        "memory": (
            replace(default, observation_keys=(*default.observation_keys, *HISTORY_KEYS)),
            GuidanceConfig().direction,
            14,
        ),
        # Twelve displaced states through both critics, and two Jacobians, per tick.
        "value_gradient": (LearnConfig(chunk_frames=0), "value_gradient", gradient_dim),
        # The same with the goal value: one critic pass, the goal value on the thirteen.
        "value_gradient_goal": (LearnConfig(chunk_frames=0), "value_gradient_goal", gradient_dim),
    }
    for name, (config, direction, env_dim) in sizes.items():
        guidance, weight_bytes = _guidance(config, env_dim, direction)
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
    # The machine's own jitter: a pure-Python spin of the default policy tick's median
    # length has no memory traffic, so its tail is interruptions alone.
    spin_us = float(np.median(ticks["default"][0]) * 1e6)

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
    print(f"policy tick p99, value_gradient direction: {p99['value_gradient']:.1f} us")
    print(
        f"policy tick p99, value_gradient with the goal value: {p99['value_gradient_goal']:.1f} us"
    )
    print("goals: policy tick p99 <= 150 us, servo tick p99 <= 15 us")
    print(f"policy tick p99 us: {p99['default']:.1f}")
    print(f"servo tick p99 us: {np.percentile(servo * 1e6, 99):.1f}")


if __name__ == "__main__":
    main()
