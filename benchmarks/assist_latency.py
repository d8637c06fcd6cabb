"""Assistance latency at batch 1: the policy tick and the servo tick, both arms.

The policy tick is the observation built from the leader/follower readings and object
features, the actor and both critics from the NumPy export (3x256 MLPs), the score's
normalisation, the intensity and the leader reference mapping. The servo tick is the
impedance law with its filter and limits. 10k calls each; goals p99 <= 150 us (policy)
and <= 15 us (servo). The last two lines read ``policy tick p99 us: <n>`` and
``servo tick p99 us: <n>``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import tempfile
import time

import numpy as np
import torch

from teleguide.assist.guidance import Guidance, GuidanceConfig
from teleguide.data.schema import action_slices, action_vector, observation_vector
from teleguide.learn import checkpoint
from teleguide.learn.calibration import Calibration
from teleguide.learn.config import LearnConfig
from teleguide.learn.export import NumpyModel
from teleguide.learn.networks import Model

SIDES = ("left", "right")


def main(calls: int = 10_000) -> None:
    config = LearnConfig(hidden=256, depth=3)
    env_dim = 14
    obs_dim, act_dim = 60 + env_dim, 16
    torch.manual_seed(0)
    model = Model(obs_dim, act_dim, config.hidden, config.depth, config.q_bound)
    model.norm.fit(torch.randn(1000, obs_dim), torch.randn(1000, act_dim))
    with tempfile.TemporaryDirectory() as tmp:
        checkpoint.save(
            tmp,
            model,
            checkpoint.model_info(config, obs_dim, act_dim),
            Calibration(-10.0, 10.0, 0.5),
        )
        bundle = NumpyModel.load(tmp)
    guidance = Guidance(bundle, GuidanceConfig(), action_slices(), {s: np.ones(7) for s in SIDES})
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
    environment = rng.normal(size=env_dim)
    dq = {s: rng.normal(size=7) * 0.1 for s in SIDES}

    def policy_tick(t):
        obs = observation_vector(leader, follower, environment)
        return guidance.policy_tick(t, obs, action_vector(command))

    policy, servo = np.empty(calls), np.empty(calls)
    for _ in range(200):  # warm-up
        policy_tick(0.0)
        guidance.servo_tick(0.0, dq)
    for i in range(calls):
        t = i * 0.002
        start = time.perf_counter()
        policy_tick(t)
        policy[i] = time.perf_counter() - start
        start = time.perf_counter()
        guidance.servo_tick(t, dq)
        servo[i] = time.perf_counter() - start
    assert guidance.faults == 0
    # The machine's own jitter: a pure-Python spin of the policy tick's median length
    # has no memory traffic, so its tail is interruptions alone.
    spin_us = float(np.median(policy) * 1e6)
    spin = np.empty(calls)
    for i in range(calls):
        start = time.perf_counter()
        end = start + spin_us * 1e-6
        while time.perf_counter() < end:
            pass
        spin[i] = time.perf_counter() - start
    for name, values in (("policy tick", policy), ("servo tick", servo), ("spin reference", spin)):
        p50, p99 = np.percentile(values * 1e6, [50, 99])
        print(f"{name}: p50 {p50:.1f} us, p99 {p99:.1f} us over {calls} calls")
    print(
        f"spin reference ({spin_us:.0f} us of plain Python, no memory traffic) is the "
        "machine's own tail; the policy tick's tail beyond it is memory: it streams 1.8 MB "
        "of float32 weights per call, about this core's whole L2"
    )
    print("goals: policy tick p99 <= 150 us, servo tick p99 <= 15 us")
    print(f"policy tick p99 us: {np.percentile(policy * 1e6, 99):.1f}")
    print(f"servo tick p99 us: {np.percentile(servo * 1e6, 99):.1f}")


if __name__ == "__main__":
    main()
