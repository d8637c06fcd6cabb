"""Training speed: critic + actor updates per second, beside d3rlpy's CQL.

Synthetic dataset of 450k transitions (observation 64, action 16), batch 256, 3x256
MLPs, 10 uniform + 10 perturbed sampled actions. One step is one critic update plus one
actor update, for both libraries (d3rlpy's CQL step also updates its temperature and
its conservative-weight multiplier). The script also measures the machine's float32
matmul throughput and reports the fraction of it that teleguide's float32 step reaches
(floating-point operations counted by torch's FlopCounterMode). Run it on an otherwise
idle machine: two threads sharing a core with another process run several times slower.

The last two lines read ``speedup vs d3rlpy: <x>`` and ``matmul fraction: <0..1>``.
Install the ``bench`` extra for the d3rlpy column (``pip install -e .[bench]``).
"""

from __future__ import annotations

import argparse
import importlib.util
import time

import torch
from torch.utils.flop_counter import FlopCounterMode

from teleguide.learn.config import LearnConfig
from teleguide.learn.cql import CQL
from teleguide.learn.networks import Model

OBS, ACT, N = 64, 16, 450_000


def matmul_peak(dtype: torch.dtype, n: int = 2048, seconds: float = 3.0) -> float:
    """Best FLOP/s of square matmuls over a few seconds."""
    a, b = torch.randn(n, n, dtype=dtype), torch.randn(n, n, dtype=dtype)
    torch.mm(a, b)
    best, end = 0.0, time.perf_counter() + seconds
    while time.perf_counter() < end:
        start = time.perf_counter()
        torch.mm(a, b)
        best = max(best, 2 * n**3 / (time.perf_counter() - start))
    return best


def synthetic(seed: int = 0) -> dict[str, torch.Tensor]:
    """Normalised-looking transitions: observations ~N(0,1), actions in the box."""
    g = torch.Generator().manual_seed(seed)
    return {
        "s": torch.randn(N, OBS, generator=g),
        "u": torch.rand(N, ACT, generator=g) * 2 - 1,
        "s2": torch.randn(N, OBS, generator=g),
        "u2": torch.rand(N, ACT, generator=g) * 2 - 1,
        "r": torch.where(torch.rand(N, generator=g) < 0.7, 1.0, -1.0),
        "done": (torch.rand(N, generator=g) < 0.003).float(),
        "y": (torch.rand(N, generator=g) < 0.1).float(),
    }


def time_teleguide(data, config: LearnConfig, steps: int) -> tuple[float, float]:
    """Updates per second and FLOPs per update."""
    torch.manual_seed(0)
    model = Model(
        obs_dim=OBS, act_dim=ACT, hidden=config.hidden, depth=config.depth, q_bound=config.q_bound
    )
    learner = CQL(model, config)
    g = torch.Generator().manual_seed(0)

    def step():
        idx = torch.randint(N, (config.batch_size,), generator=g)
        learner.update({k: v[idx] for k, v in data.items()}, g)

    for _ in range(10):
        step()
    counter = FlopCounterMode(display=False)
    with counter:
        step()
    start = time.perf_counter()
    for _ in range(steps):
        step()
    return steps / (time.perf_counter() - start), float(counter.get_total_flops())


def time_d3rlpy(data, config: LearnConfig, steps: int) -> float | None:
    """d3rlpy's CQL updates per second on the same shapes, or None if not installed."""
    if importlib.util.find_spec("d3rlpy") is None:
        return None
    import d3rlpy
    from d3rlpy.models.encoders import VectorEncoderFactory

    terminals = data["done"].numpy().copy()
    terminals[-1] = 1.0
    dataset = d3rlpy.dataset.MDPDataset(
        observations=data["s"].numpy(),
        actions=data["u"].numpy(),
        rewards=data["r"].numpy()[:, None],
        terminals=terminals,
    )
    encoder = VectorEncoderFactory(hidden_units=[config.hidden] * config.depth)
    cql = d3rlpy.algos.CQLConfig(
        batch_size=config.batch_size,
        n_action_samples=config.n_uniform,
        actor_encoder_factory=encoder,
        critic_encoder_factory=encoder,
    ).create(device="cpu:0")
    cql.build_with_dataset(dataset)
    batches = [dataset.sample_transition_batch(config.batch_size) for _ in range(16)]
    for b in batches[:5]:
        cql.update(b)
    start = time.perf_counter()
    for i in range(steps):
        cql.update(batches[i % len(batches)])
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument(
        "--bf16",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="bfloat16 autocast of teleguide's updates",
    )
    args = parser.parse_args()
    torch.set_flush_denormal(True)
    config = LearnConfig(
        hidden=256, depth=3, n_uniform=10, n_perturbed=10, batch_size=256, bf16=args.bf16
    )
    data = synthetic()
    peak32 = matmul_peak(torch.float32)
    peak16 = matmul_peak(torch.bfloat16)
    fp32_rate, flops = time_teleguide(
        data, LearnConfig(**{**config.__dict__, "bf16": False}), args.steps
    )
    rate = time_teleguide(data, config, args.steps)[0] if args.bf16 else fp32_rate
    d3 = time_d3rlpy(data, config, args.steps)
    print(f"threads: {torch.get_num_threads()}, torch {torch.__version__}")
    print(f"matmul peak: float32 {peak32 / 1e9:.0f} GFLOP/s, bfloat16 {peak16 / 1e9:.0f} GFLOP/s")
    print(f"FLOPs per step (critic + actor): {flops / 1e9:.2f} G")
    print(f"teleguide float32: {fp32_rate:.1f} steps/s ({fp32_rate * flops / 1e9:.0f} GFLOP/s)")
    if args.bf16:
        print(f"teleguide bf16 autocast: {rate:.1f} steps/s ({rate * flops / 1e9:.0f} GFLOP/s)")
    print(f"d3rlpy CQL: {'not installed' if d3 is None else f'{d3:.1f} steps/s'}")
    if args.bf16:
        print(f"bf16 step FLOP/s over the float32 peak: {rate * flops / peak32:.2f}")
    print("goals: >= 2x d3rlpy, >= 0.5 of the float32 matmul peak")
    print("speedup: the fastest teleguide step (bf16 unless --no-bf16) over d3rlpy's;")
    print("matmul fraction: the float32 step's FLOP/s over the float32 matmul peak")
    print(f"speedup vs d3rlpy: {'n/a' if d3 is None else f'{rate / d3:.2f}'}")
    print(f"matmul fraction: {fp32_rate * flops / peak32:.2f}")


if __name__ == "__main__":
    main()
