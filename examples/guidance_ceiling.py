"""How much could the guidance help if its direction were right? (the ceiling)

Runs ``factr`` and ``ours`` on the same validation operators. Here ``ours`` takes its
direction from the goal-knowing oracle (``teleguide.diagnostics.oracle``: the part steered
toward its goal, held back while misaligned over it) and keeps the trained model's critic
and warning for the intensity. Each configuration is a law x ``K_max`` x intensity
(``q``: the critic's ``Q~``, the paper's; ``warning``: the fitted warning; ``const``: g fixed
at 1). A learned direction can only do worse; what it must reach is in the table.

    python examples/guidance_ceiling.py --task peg_insert --model runs/models/peg_insert \
        --laws anisotropic --k-max 1 5 15 --intensities q const
"""

from __future__ import annotations

from dataclasses import dataclass
from multiprocessing import Pool
from pathlib import Path

import numpy as np
import tyro

from teleguide.assist.guidance import GuidanceConfig, Law
from teleguide.diagnostics.approach import goal_error
from teleguide.diagnostics.oracle import CAP, GAIN, OracleDirection
from teleguide.eval.paired import capped_time, mcnemar_one_sided
from teleguide.learn.export import NumpyModel
from teleguide.sim.rollout import run_episode
from teleguide.sim.tasks import get_task


@dataclass(frozen=True)
class Args:
    """Which critic, which laws, gains and intensities, and the oracle's correction."""

    task: str  # peg_insert, cup_handover or pen_uncap (its placement)
    model: Path  # checkpoint directory: its critic and warning set the intensity
    trials: int = 40
    seed: int = 70_000  # validation operators, never the held-out ones
    laws: tuple[Law, ...] = ("anisotropic",)
    k_max: tuple[float, ...] = (1.0, 15.0)  # Nm s/rad, velocity gains to compare
    intensities: tuple[str, ...] = ("const",)  # q, warning or const (g = 1)
    gain: float = GAIN  # 1/s, lateral correction per metre of offset
    cap: float = CAP  # m/s, largest correction
    window: float = 0.10  # m above the goal where the correction starts
    floor: float = -0.03  # m, where it stops: 3 cm into the hole, where a peg jams
    hold_back: bool = True  # the oracle's vertical part (False: lateral only)
    keep_orientation: bool = False  # map by J^+ (orientation held), as the first rows did
    workers: int = 2  # processes


Config = tuple[str, Law, float, str]  # (name, law, K_max, intensity)


def guidance_for(law: Law, k_max: float, intensity: str) -> GuidanceConfig:
    """The guidance of one configuration (the direction is the oracle's whatever it says)."""
    if intensity not in ("q", "warning", "const"):
        raise ValueError(f"intensity must be q, warning or const; got {intensity!r}")
    fixed = 1.0 if intensity == "const" else None
    risk = "warning" if intensity == "warning" else "q"
    return GuidanceConfig(K_max=k_max, law=law, risk=risk, fixed_g=fixed, direction="actor")


def trial(job: tuple[Args, Config, int]) -> tuple[str, int, str, float, float, float]:
    """One validation trial: (configuration, trial, cause, end time, and over the final
    approach the mean intensity and the mean of the largest joint's guidance torque in
    Nm; NaN for factr or when it never got there)."""
    args, (name, law, k_max, intensity), i = job
    skill = "intermediate" if i % 2 == 0 else "novice"
    if name == "factr":
        episode = run_episode(args.task, "factr", skill, args.seed + i)
        return name, i, episode.outcome.cause, episode.outcome.time, np.nan, np.nan
    model = NumpyModel.load(args.model)
    oracle = OracleDirection(
        model,
        args.task,
        args.gain,
        args.cap,
        args.window,
        args.floor,
        args.hold_back,
        args.keep_orientation,
    )
    guidance = guidance_for(law, k_max, intensity)
    episode = run_episode(args.task, "ours", skill, args.seed + i, model=oracle, guidance=guidance)
    f, names = episode.frames, get_task(args.task).feature_names()
    near = np.array(
        [
            goal_error(args.task, e, names, args.window, args.floor) is not None
            for e in f["environment_state"]
        ],
        dtype=bool,
    )
    cause, time = episode.outcome.cause, episode.outcome.time
    if not near.any():
        return name, i, cause, time, np.nan, np.nan
    g, torque = f["assist.g"][near], np.abs(f["assist.tau_guide"][near]).max(axis=1)
    return name, i, cause, time, float(g.mean()), float(torque.mean())


def configurations(args: Args) -> list[Config]:
    """factr, then every law x K_max x intensity."""
    configs: list[Config] = [("factr", "attractor", 0.0, "const")]
    for law in args.laws:
        for k in args.k_max:
            for intensity in args.intensities:
                configs.append((f"{law}, K_max {k:g}, g {intensity}", law, k, intensity))
    return configs


def main(args: Args) -> None:
    """Run factr and each configuration on the same trials and print the table."""
    configs = configurations(args)
    jobs = [(args, c, i) for c in configs for i in range(args.trials)]
    with Pool(args.workers) as pool:
        results = pool.map(trial, jobs, chunksize=1)
    print(f"{args.task}, {args.trials} trials from seed {args.seed}, oracle direction")
    print(
        "| configuration | success | rescued / lost (p) | paired time (s) | restricted mean (s) "
        "| g in the approach | torque there (Nm) | failures |"
    )
    print("|---|---|---|---|---|---|---|---|")
    by = {c[0]: sorted((r for r in results if r[0] == c[0]), key=lambda r: r[1]) for c in configs}
    reference = [(r[2] == "success", r[3]) for r in by["factr"]]
    for name, *_ in configs:
        rows = by[name]
        ours = [(r[2] == "success", r[3]) for r in rows]
        rescued = sum(o and not f for (f, _), (o, _) in zip(reference, ours, strict=True))
        lost = sum(f and not o for (f, _), (o, _) in zip(reference, ours, strict=True))
        both = [t - u for (f, u), (o, t) in zip(reference, ours, strict=True) if f and o]
        rmst = np.mean([capped_time(o, t) for o, t in ours])
        g = [r[4] for r in rows if np.isfinite(r[4])]
        torque = [r[5] for r in rows if np.isfinite(r[5])]
        causes = sorted({r[2] for r in rows if r[2] != "success"})
        failures = ", ".join(f"{c} {sum(r[2] == c for r in rows)}" for c in causes)
        cells = [
            name,
            f"{sum(s for s, _ in ours)}/{len(rows)}",
            f"{rescued} / {lost} ({mcnemar_one_sided(rescued, lost):.2g})",
            f"{np.mean(both):+.2f}" if both else "-",
            f"{rmst:.2f}",
            f"{np.mean(g):.2f}" if g else "-",
            f"{np.mean(torque):.3f}" if torque else "-",
            failures,
        ]
        print("| " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main(tyro.cli(Args))
