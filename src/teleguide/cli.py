"""One command line: ``teleguide demo | teleop | tasks | collect | inspect | train``."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import Annotated

import tyro

from teleguide.learn.config import LearnConfig
from teleguide.teleop.methods import METHODS


def demo(task: str = "cup_handover", trials: int = 6, workers: int = 2) -> None:
    """Run the demo on the simulated default and print its tables."""
    from teleguide.demo import run_demo

    run_demo(task=task, trials=trials, workers=workers)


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
) -> None:
    """Collect episodes with simulated operators into a LeRobot v3 dataset at ``out``
    (resumed when it exists), and write its summary.json."""
    from teleguide.sim.collect import CollectConfig
    from teleguide.sim.collect import collect as run

    try:
        config = CollectConfig(task, method, episodes, operators, seed, out, workers, model)
    except (KeyError, ValueError) as error:
        raise SystemExit(str(error)) from None
    summary = run(config)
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
    from teleguide.learn.train import train as run

    try:
        metrics = run(dataset, out, config, labels=labels)
    except DatasetError as error:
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
        }
    )


if __name__ == "__main__":
    main()
