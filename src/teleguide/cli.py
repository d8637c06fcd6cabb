"""One command line: ``teleguide demo | teleop | tasks | collect | inspect | train |
evaluate``."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import Annotated

import tyro

from teleguide.learn.config import LearnConfig
from teleguide.teleop.methods import METHODS


def demo(
    out: Path = Path("runs/demo"),
    episodes: int = 80,
    trials: int = 10,
    steps: int = 2000,
    workers: int = 2,
) -> None:
    """The whole pipeline on the simulated default for two tasks: collect (mixed
    operators, factr), train, evaluate every method on held-out operators, print the
    table. ``make demo`` runs it."""
    from teleguide.data.lerobot import DatasetError
    from teleguide.demo import press_table
    from teleguide.eval.pipeline import PipelineConfig, run_pipeline
    from teleguide.learn.checkpoint import CheckpointError

    press_table(("gello", "factr"))
    base = PipelineConfig()
    learn = LearnConfig(**{**base.learn.__dict__, "steps": steps})
    try:
        run_pipeline(
            PipelineConfig(episodes=episodes, trials=trials, learn=learn, out=out, workers=workers)
        )
    except (DatasetError, CheckpointError) as error:
        hint = f"an earlier demo's {out} is in the way: move it aside"
        raise SystemExit(f"error: {error}\n({hint})") from None


def evaluate(
    tasks: str = "pen_uncap,cup_handover",
    methods: str = "human,gello,vr,factr,ours",
    trials: int = 10,
    models: Path | None = None,
    seed: int = 100_000,
    out: Path = Path("runs/evaluate"),
    workers: int = 2,
    protocol: str = "quick",
) -> None:
    """Every task x method x trial with held-out operators (resumable); writes
    results.json, table.md/.csv/.tex, the figures and report.md. ``--protocol paper``:
    every task, 40 trials per task and method."""
    from teleguide.eval.protocol import EvalConfig, paper_protocol
    from teleguide.eval.protocol import evaluate as run
    from teleguide.eval.report import markdown_table, write_report

    if protocol not in ("quick", "paper"):
        raise SystemExit(f"unknown protocol {protocol!r}; expected quick or paper")
    try:
        config = EvalConfig(
            tuple(tasks.split(",")),
            tuple(methods.split(",")),
            trials,
            models,
            seed,
            out=out,
            workers=workers,
        )
        if protocol == "paper":
            config = paper_protocol(config)
        trials_run = run(config)
    except (KeyError, ValueError, FileNotFoundError) as error:
        raise SystemExit(f"error: {error}") from None
    data = write_report(config, trials_run)
    print(markdown_table(data["results"], list(config.tasks), list(config.methods)))


def teleop(
    method: str = "factr",
    overshoot: float = 0.04,
    stiffness: float = 4.0,
    out: Path | None = None,
) -> None:
    """One simulated press with one method; ``--out`` writes the result as JSON."""
    from teleguide.demo import press

    if method not in METHODS:
        raise SystemExit(f"unknown method {method!r}; expected one of {METHODS}")
    result = press(method, overshoot=overshoot, stiffness=stiffness)
    text = json.dumps(asdict(result), indent=2)
    print(text)
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text + "\n")


def tasks() -> None:
    """List the simulated tasks, one line each."""
    from teleguide.sim.tasks import list_tasks

    for name, description in list_tasks().items():
        print(f"{name:14s} {description}")


def collect(
    task: str,
    method: str = "factr",
    episodes: int = 10,
    operators: str = "mixed",
    seed: int = 0,
    out: Path = Path("runs/collect"),
    workers: int = 1,
    model: Path | None = None,
    explore_std: float = 0.0,
    explore_hz: float = 1.0,
) -> None:
    """Collect episodes with simulated operators into a LeRobot v3 dataset at ``out``
    (resumed when it exists), and write its summary.json. ``explore_std`` (Nm) adds a
    random exploration torque on the leaders, low-passed at ``explore_hz``, which the
    operator feels and corrects."""
    from teleguide.sim.collect import CollectConfig
    from teleguide.sim.collect import collect as run

    try:
        summary = run(
            CollectConfig(
                task=task,
                method=method,
                episodes=episodes,
                operators=operators,
                seed=seed,
                out=out,
                workers=workers,
                model=model,
                explore_std=explore_std,
                explore_hz=explore_hz,
            )
        )
    except (KeyError, ValueError) as error:  # a bad setting, or a folder it cannot resume
        raise SystemExit(f"error: {error}") from None
    print(
        json.dumps(
            {k: summary[k] for k in ("episodes", "successes", "failures", "causes", "by_skill")},
            indent=2,
        )
    )


def inspect(
    path: tyro.conf.Positional[Path],
    plot: int | None = None,
    out: Path | None = None,
    labels: Path | None = None,
) -> None:
    """Summarise a dataset; ``--plot K`` draws episode K's joints and contact torques to
    ``--out`` (default ``PATH/episode_K.png``)."""
    from teleguide.data.inspect import format_summary, plot_episode, summarize_dataset
    from teleguide.data.lerobot import DatasetError
    from teleguide.data.reader import load_dataset

    try:
        dataset = load_dataset(path, labels=labels)
        print(format_summary(summarize_dataset(dataset)))
        if plot is not None:
            target = plot_episode(dataset, plot, out or path / f"episode_{plot}.png")
            print(f"plot      {target}")
    except (DatasetError, KeyError) as error:
        raise SystemExit(f"error: {error}") from None


def train(
    dataset: Path,
    out: Path,
    config: Annotated[LearnConfig, tyro.conf.arg(name="")] = LearnConfig(),
    labels: Path | None = None,
) -> None:
    """Train the critic and actor on a dataset; writes the checkpoint, losses.csv,
    metrics.json and scores.png to ``out`` (resumes from ``out/train_state``)."""
    from teleguide.data.lerobot import DatasetError
    from teleguide.learn.checkpoint import CheckpointError
    from teleguide.learn.train import train as run

    try:
        metrics = run(dataset, out, config, labels=labels)
    except (DatasetError, CheckpointError) as error:
        raise SystemExit(f"error: {error}") from None
    keys = ("auroc_q", "auroc_aux", "lead_time_median_s", "false_alarm_rate", "heldout_episodes")
    print(json.dumps({k: metrics[k] for k in keys}, indent=2))


def main() -> None:
    """Entry point of the ``teleguide`` command."""
    tyro.extras.subcommand_cli_from_dict(
        {
            "demo": demo,
            "teleop": teleop,
            "tasks": tasks,
            "collect": collect,
            "inspect": inspect,
            "train": train,
            "evaluate": evaluate,
        }
    )


if __name__ == "__main__":
    main()
