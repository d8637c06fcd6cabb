"""The whole pipeline on the embedded default: collect, train, evaluate, report.

Per task: ``episodes`` episodes with mixed operators under ``factr`` and no assistance,
then a critic and actor trained on them (one process per task), then every method
evaluated on held-out operators, and the report written.
"""

from __future__ import annotations

import multiprocessing as mp
import time
from dataclasses import dataclass
from pathlib import Path

from teleguide.eval.protocol import EvalConfig, evaluate
from teleguide.eval.report import markdown_table, write_report
from teleguide.learn.config import LearnConfig
from teleguide.sim.collect import CollectConfig, collect


@dataclass(frozen=True)
class PipelineConfig:
    """The demo's scale: small enough for a 2-core laptop in minutes."""

    tasks: tuple[str, ...] = ("pen_uncap", "cup_handover")
    episodes: int = 80  # collected per task
    trials: int = 10  # evaluated per task and method
    methods: tuple[str, ...] = ("human", "gello", "vr", "factr", "ours")
    # With the goal value, which ours's direction follows (GuidanceConfig.gradient_value).
    learn: LearnConfig = LearnConfig(steps=2000, bf16=True, save_every=500)
    # Who watches the collection and may take the leaders over (CollectConfig.intervene):
    # the chosen ours learns from collections an expert watched (its held-out runs,
    # docs/results/interventions.md). None: the operators alone.
    intervene: str | None = "expert"
    seed: int = 0
    out: Path = Path("runs/demo")
    workers: int = 2


def _train_one(job: tuple[str, str, LearnConfig]) -> tuple[str, dict]:
    import torch

    from teleguide.learn.train import train

    dataset, out, config = job
    torch.set_num_threads(1)  # one process per task shares the cores
    return out, train(dataset, out, config, progress=False)


def run_pipeline(config: PipelineConfig, progress: bool = True) -> dict:
    """Run every stage, print the table, and return results.json's content."""
    out = Path(config.out)
    start = time.perf_counter()
    for i, task in enumerate(config.tasks):
        watched = f", an {config.intervene} watching" if config.intervene else ""
        print(
            f"[collect] {task}: {config.episodes} episodes, mixed operators, factr{watched}",
            flush=True,
        )
        collect(
            CollectConfig(
                task=task,
                method="factr",
                episodes=config.episodes,
                operators="mixed",
                seed=config.seed + 10_000 * i,
                out=out / "data" / task,
                workers=config.workers,
                intervene=config.intervene,
            ),
            progress=progress,
        )
    print(f"[train] {', '.join(config.tasks)}: {config.learn.steps} updates each", flush=True)
    jobs = [(str(out / "data" / t), str(out / "models" / t), config.learn) for t in config.tasks]
    if config.workers == 1 or len(jobs) == 1:
        trained = [_train_one(j) for j in jobs]
    else:
        with mp.get_context("spawn").Pool(min(config.workers, len(jobs))) as pool:
            trained = pool.map(_train_one, jobs)
            # Let the workers exit on their own: terminated, they leave their semaphores
            # for the resource tracker to complain about at shutdown.
            pool.close()
            pool.join()
    for path, metrics in trained:
        print(
            f"  {Path(path).name}: AUROC(1-Q~) {metrics['auroc_q']:.3f}, AUROC(aux) "
            f"{metrics['auroc_aux']:.3f}; risk {metrics['risk']}: time-matched AUROC "
            f"{metrics['time_matched_auroc']:.3f}, lead {metrics['lead_time_median_s']:.2f} s, "
            f"false alarms {metrics['false_alarm_rate']:.2f}",
            flush=True,
        )
    evaluation = EvalConfig(
        tasks=tuple(config.tasks),
        methods=tuple(config.methods),
        trials=config.trials,
        models=out / "models",
        out=out / "evaluate",
        workers=config.workers,
    )
    print(
        f"[evaluate] {len(config.methods)} methods x {config.trials} held-out trials per task",
        flush=True,
    )
    trials = evaluate(evaluation, progress=progress)
    data = write_report(evaluation, trials)
    print(f"\n{markdown_table(data['results'], list(config.tasks), list(config.methods))}")
    print(f"\nreport: {out / 'evaluate' / 'report.md'} ({time.perf_counter() - start:.0f} s)")
    return data
