"""One command line: ``teleguide demo | teleop | calibrate | tasks | methods | collect |
collect-hw | inspect | train | score | evaluate | sweep | replay``.

Each command takes its stage's config whole (tyro builds the flags from the frozen
dataclass), and every refusal of the library, a :class:`teleguide.errors.TeleguideError`,
ends the command with one line ``error: ...`` and exit status 2.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Mapping
from dataclasses import asdict, replace
from datetime import UTC
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Literal

import tyro

from teleguide.errors import CheckpointError, DatasetError, TeleguideError, check_name
from teleguide.eval.protocol import EvalConfig
from teleguide.eval.sweep import SweepConfig
from teleguide.learn.config import LearnConfig
from teleguide.sim.collect import CollectConfig
from teleguide.strict_json import dumps
from teleguide.teleop.registry import LEADER_LAWS

if TYPE_CHECKING:
    from teleguide.hw.station import StationConfig
    from teleguide.robot.coupling import JointCoupling
    from teleguide.teleop.gravity import GravityCompensation
    from teleguide.teleop.interfaces import Robot, Teleoperator

    StationParts = tuple[
        StationConfig, Robot, Teleoperator, Mapping[str, JointCoupling], GravityCompensation
    ]

EXIT_REFUSED = 2  # as argparse (and tyro) exit on a bad command line
# What train and score print of metrics.json.
SUMMARY_KEYS = (
    "auroc_q",
    "auroc_aux",
    "risk",
    "time_matched_auroc",
    "early_auroc_0_5s",
    "early_auroc_1s",
    "lead_time_median_s",
    "false_alarm_rate",
    "heldout_episodes",
)
# What train and score print of its cross_validated block (each with its interval).
CROSS_VALIDATED_KEYS = (
    "time_matched_auroc",
    "early_auroc_0_5s",
    "early_auroc_1s",
    "lead_time_median_s",
    "false_alarm_rate",
    "logistic_auroc",
    "difference_to_logistic",
)

Whole = tyro.conf.arg(name="")  # a config's fields as top-level flags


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
    from teleguide.demo import press_table
    from teleguide.eval.pipeline import PipelineConfig, run_pipeline

    press_table(("gello", "factr"))
    base = PipelineConfig()
    learn = replace(base.learn, steps=steps)
    try:
        run_pipeline(
            PipelineConfig(episodes=episodes, trials=trials, learn=learn, out=out, workers=workers)
        )
    except (DatasetError, CheckpointError) as error:
        hint = f"an earlier demo's {out} is in the way: move it aside"
        raise type(error)(f"{error} ({hint})") from None


def evaluate(
    config: Annotated[EvalConfig, Whole] = EvalConfig(),
    protocol: Literal["quick", "paper"] = "quick",
) -> None:
    """Every task x method x trial with held-out operators (resumable); writes
    results.json, table.md/.csv/.tex, the figures and report.md. ``--protocol paper``:
    the paper's tasks (Table I's two groups), 40 trials per task and method (or
    ``--trials N``)."""
    from teleguide.eval.protocol import evaluate as run
    from teleguide.eval.protocol import paper_protocol
    from teleguide.eval.report import markdown_table, write_report

    if protocol == "paper":
        config = paper_protocol(config)
    trials_run = run(config)
    data = write_report(config, trials_run)
    print(markdown_table(data["results"], list(config.tasks), list(config.methods)))


def sweep(config: Annotated[SweepConfig, Whole] = SweepConfig()) -> None:
    """A grid of guidance settings (laws x risks x K_max x directions), each ``ours`` against one
    ``factr`` run on the same validation trials (resumable); writes and prints OUT/sweep.md
    (per task and pooled: rescued / lost with McNemar's p, RMST, SCT, paired time)."""
    from teleguide.eval.sweep import sweep as run

    print(run(config))


def teleop(
    method: str = "factr",
    robot: Literal["sim", "xarm"] = "sim",
    leader: Literal["sim", "dynamixel"] = "sim",
    station: Path | None = None,
    duration: float = 60.0,
    overshoot: float = 0.04,
    stiffness: float = 4.0,
    out: Path | None = None,
    model: Path | None = None,
) -> None:
    """One leader law (passive, gello, factr). On the simulation (the default): one
    press, printed (``--out`` writes it as JSON). On the real station (``--robot xarm
    --leader dynamixel --station FILE``, the file as :func:`teleguide.hw.station.
    load_station` reads it): teleoperate for ``duration`` seconds and print the loop's
    rate report; there ``--method ours --model DIR`` adds the value-guided impedance to
    ``factr``, from a model trained without object poses (docs/hardware.md)."""
    from teleguide.errors import ConfigError

    hardware = robot == "xarm" or leader == "dynamixel"
    if method == "ours":
        if not hardware or model is None:
            raise ConfigError("teleop --method ours runs on the real station, with --model DIR")
    else:
        check_name("leader law", method, LEADER_LAWS)
    if hardware:
        _teleop_hardware(method, robot, leader, station, duration, model)
        return
    from teleguide.demo import press

    result = press(method, overshoot=overshoot, stiffness=stiffness)
    text = dumps(asdict(result), indent=2)
    print(text)
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text + "\n")


def _teleop_hardware(
    method: str,
    robot: str,
    leader: str,
    station: Path | None,
    duration: float,
    model: Path | None = None,
) -> None:
    _check_station(robot, leader, station)
    _require_hw_extra()
    from teleguide.hw.assist import station_model
    from teleguide.hw.station import run_station

    assist = None if model is None else station_model(model)  # refused before arms move
    law = "factr" if method == "ours" else method  # ours is factr plus the guidance
    config, followers, leaders, couplings, gravity = _station_parts(law, robot, leader, station)
    report = run_station(config, followers, leaders, couplings, gravity, duration, model=assist)
    print(report.line(config.session.servo_dt))


def _check_station(robot: str, leader: str, station: Path | None) -> Path:
    from teleguide.errors import ConfigError

    if (robot, leader) != ("xarm", "dynamixel") or station is None:
        raise ConfigError("the real station is --robot xarm --leader dynamixel --station FILE")
    return station


def _station_parts(method: str, robot: str, leader: str, station: Path | None) -> StationParts:
    """The station's config (with the command's leader law), its followers and
    leaders (sharing one fault latch), and the leader law's couplings and gravity."""
    station = _check_station(robot, leader, station)
    _require_hw_extra()
    from teleguide.arms import SIDES
    from teleguide.hw.dynamixel.leader import DynamixelLeader
    from teleguide.hw.safety import Faults
    from teleguide.hw.station import load_station
    from teleguide.hw.xarm.follower import XArmFollowerPair
    from teleguide.sim.backend import SimPlatform
    from teleguide.teleop.gravity import GravityCompensation

    config = replace(load_station(station), method=method)  # the law is the command's
    faults = Faults()  # one latch for the four arms
    platform = SimPlatform()  # the leader's model (gravity) and the couplings
    lm = platform.leader_model
    gravity = GravityCompensation(
        platform.gravity_model, {s: platform.dadr(lm, platform.leader_joints[s]) for s in SIDES}
    )
    return (
        config,
        XArmFollowerPair(config.follower, faults=faults),
        DynamixelLeader(config.leader, faults=faults),
        platform.couplings,
        gravity,
    )


def collect_hw(
    station: Path | None = None,
    out: Path = Path("runs/station"),
    episodes: int = 10,
    method: str = "factr",
    robot: str = "xarm",
    leader: str = "dynamixel",
    operator: str = "operator",
    skill: str = "unknown",
    duration: float = 60.0,
    task: str = "bimanual teleoperation",
    interventions: bool = False,
) -> None:
    """Collect labelled episodes on the real station (``--robot xarm --leader
    dynamixel --station FILE``) into a LeRobot v3 dataset at ``out`` (appended to when
    it exists), each up to ``duration`` seconds, and write its summary.json. After each
    episode press s (success), f (failure), d (discard) or q (quit); during one, x marks
    the failure frame and s, f, d or q end it at once. A USB foot pedal set to type
    those keys works the same. ``skill``: expert, intermediate, novice or unknown. With
    ``--interventions``, an expert standing by presses i as it takes the leaders over
    and again as it hands them back; the frames record ``intervention``."""
    from teleguide.hw.labels import TerminalLabels
    from teleguide.hw.recording import RecordingConfig, record_episodes
    from teleguide.sim.operator import SKILLS

    check_name("leader law", method, LEADER_LAWS)
    _check_station(robot, leader, station)
    check_name("skill", skill, (*SKILLS, "unknown"))
    config = RecordingConfig(
        out=out,
        episodes=episodes,
        duration=duration,
        operator=operator,
        skill=skill,
        task=task,
        interventions=interventions,
    )
    parts = _station_parts(method, robot, leader, station)
    with TerminalLabels() as labels:
        summary = record_episodes(config, *parts, labels=labels)
    keys = ("episodes", "successes", "failures", "sessions_this_run", "discarded_this_run")
    print(dumps({k: summary[k] for k in keys}, indent=2))


def calibrate(
    side: Literal["left", "right"],
    port: str,
    out: Path,
    models: tuple[str, ...] = ("XL330-M288-T",) * 7,
    signs: tuple[float, ...] = (1.0,) * 7,
    trigger_model: str = "XL330-M077-T",
    baudrate: int = 4_000_000,
) -> None:
    """Calibrate one DYNAMIXEL leader arm (servos 1-7, trigger 8; torque stays off):
    hold it at the follower's home pose, then release and squeeze the trigger, pressing
    Enter at each prompt; writes the arm's calibration file to ``out``."""
    from datetime import datetime

    import dynamixel_sdk as sdk

    from teleguide.errors import HardwareError
    from teleguide.hw.dynamixel.calibration import calibrate_arm, read_positions, save
    from teleguide.hw.dynamixel.config_dynamixel import DynamixelArmConfig
    from teleguide.hw.dynamixel.leader import check_latency_timer
    from teleguide.robot.arm import XARM7_HOME
    from teleguide.sim.backend import SimPlatform

    arm = DynamixelArmConfig(port=port, models=models, signs=signs, trigger_model=trigger_model)
    check_latency_timer(port)
    bus = sdk.PortHandler(port)
    if not (bus.openPort() and bus.setBaudRate(baudrate)):
        raise HardwareError(f"{port}: cannot open at {baudrate} baud")
    try:
        pose = SimPlatform().couplings[side].to_leader(XARM7_HOME)
        ids = (*arm.ids, arm.trigger_id)
        calibration = calibrate_arm(
            arm,
            side,
            pose,
            read=lambda: read_positions(bus, ids, sdk),
            ask=lambda text: input(text + " "),
            date=datetime.now(UTC).isoformat(timespec="seconds"),
        )
    finally:
        bus.closePort()
    save(calibration, out)
    print(f"wrote {out}")


def _require_hw_extra() -> None:
    from importlib.util import find_spec

    from teleguide.errors import ConfigError

    missing = [m for m in ("dynamixel_sdk", "xarm") if find_spec(m) is None]
    if missing:
        raise ConfigError(
            f"the real station needs the hw extra ({', '.join(missing)}): pip install -e '.[hw]'"
        )


def tasks() -> None:
    """List the simulated tasks, one line each, with the paper's group (``-``: a task
    the paper does not have)."""
    from teleguide.sim.tasks import group_of, list_tasks

    for name, description in list_tasks().items():
        group = group_of(name)
        print(f"{name:14s} {'-' if group is None else f'group {group}':8s} {description}")


def methods() -> None:
    """List the teleoperation methods (the rows of the result table), one line each."""
    from teleguide.teleop.registry import list_methods

    for name, description in list_methods().items():
        print(f"{name:14s} {description}")


def collect(config: Annotated[CollectConfig, Whole]) -> None:
    """Collect episodes with simulated operators into a LeRobot v3 dataset at ``out``
    (resumed when it exists), and write its summary.json. ``explore_std`` (Nm) adds a
    random exploration torque on the leaders, low-passed at ``explore_hz``, which the
    operator feels and corrects. ``--intervene expert`` has an expert watch each episode
    and take the leaders over where a careful step goes wrong (HG-DAgger); the frames
    record ``intervention``."""
    from teleguide.sim.collect import collect as run

    summary = run(config)
    keys = ("episodes", "successes", "failures", "causes", "by_skill", "takeovers")
    print(dumps({k: summary[k] for k in keys if k in summary}, indent=2))


def inspect(
    path: tyro.conf.Positional[Path],
    plot: int | None = None,
    out: Path | None = None,
    labels: Path | None = None,
    verify: bool = False,
) -> None:
    """Summarise a dataset; ``--verify`` reads every data file and reports the first
    corrupt one; ``--plot K`` draws episode K's joints and contact torques to ``--out``
    (default ``PATH/episode_K.png``)."""
    from teleguide.data.inspect import (
        format_summary,
        format_verification,
        plot_episode,
        summarize_dataset,
        verify_dataset,
    )
    from teleguide.data.reader import load_dataset

    dataset = load_dataset(path, labels=labels)
    print(format_summary(summarize_dataset(dataset)))
    if verify:
        print(format_verification(verify_dataset(path, labels=labels)))
    if plot is not None:
        target = plot_episode(dataset, plot, out or path / f"episode_{plot}.png")
        print(f"plot      {target}")


def replay(
    dataset: tyro.conf.Positional[Path],
    episode: int = 0,
    out: Path | None = None,
    viewer: bool = False,
    speed: float = 1.0,
) -> None:
    """Log one recorded episode to a rerun recording (``--out``, default
    ``DATASET/episode_K.rrd``), headless: both arms' joints, the contact and leader
    torques, the assistance's Q~, g and guidance torque where recorded, the cameras,
    and the outcome and failure frame as events, on one timeline. Open it with
    ``rerun FILE``. Needs the viz extra. ``--viewer`` instead plays the episode's poses
    in MuJoCo's passive viewer at ``--speed`` times real time (needs a display)."""
    if viewer:
        from teleguide.viz.viewer import view

        shown = view(dataset, episode, speed=speed)
        print(f"showed {shown} frames of episode {episode}")
        return
    from teleguide.viz.rerun_log import replay as run

    target = run(dataset, episode, out or dataset / f"episode_{episode}.rrd")
    print(f"wrote {target}")


def train(
    dataset: Path,
    out: Path,
    config: Annotated[LearnConfig, Whole] = LearnConfig(),
    labels: Path | None = None,
) -> None:
    """Train the critic and actor on a dataset; writes the checkpoint, losses.csv,
    metrics.json and scores.png to ``out`` (resumes from ``out/train_state``); with
    ``--dynamics-steps`` > 0, then the look-ahead model of the ``model`` direction
    (``dynamics.safetensors``, on the simulated platform's geometry); on a dataset that
    records interventions (``collect --intervene``) and ``--takeover-steps`` > 0, the
    takeover model of the ``intervention`` direction (``takeover.safetensors``)."""
    from teleguide.data.reader import load_dataset
    from teleguide.data.schema import INTERVENTION
    from teleguide.learn.train import train as run

    metrics = run(dataset, out, config, labels=labels)
    _print_summary(metrics)
    if config.takeover_steps > 0 and INTERVENTION in load_dataset(dataset, labels).features:
        from teleguide.sim.lookahead import fit_takeover

        taken = fit_takeover(out, config)
        print(
            f"takeover model: {taken['examples']} frames near a goal, "
            f"{taken['takeover_examples']} of them the expert's ({taken['weighting']})"
        )
    if config.dynamics_steps > 0:
        from teleguide.sim.lookahead import fit_lookahead

        meta = fit_lookahead(out, config)
        print(
            f"look-ahead model: {meta['examples']} chunks, variance left by the rigid motion "
            f"{meta['unexplained_rigid']:.3f}, by the fitted model {meta['unexplained_fitted']:.3f}"
        )


def _print_summary(metrics: dict) -> None:
    """The summary of ``metrics.json``; with folds, the pooled figures and intervals."""
    print(dumps({k: metrics[k] for k in SUMMARY_KEYS}, indent=2))
    pooled = metrics.get("cross_validated")
    if pooled is None:
        return
    print(
        f"cross-validated over {pooled['episodes']} episodes ({pooled['failures']} failed), "
        f"{pooled['folds']} folds, risk {pooled['risk']}:"
    )
    for name in CROSS_VALIDATED_KEYS:
        low, high = pooled[f"{name}_interval"]
        print(f"  {name}: {pooled[name]:.3f} [{low:.3f}, {high:.3f}]")


def score(
    model: tyro.conf.Positional[Path],
    dataset: Path | None = None,
    labels: Path | None = None,
    risk: Literal["q", "aux", "combined", "either"] | None = None,
    false_alarm_target: float | None = None,
    out: Path | None = None,
) -> None:
    """Score a trained model's failure warning again, every risk and reference: on its
    held-out episodes, or on every episode of ``--dataset`` (with ``--labels``, as for
    train), the warning refitted on the model's calibration episodes as in training;
    ``--risk`` and ``--false-alarm-target`` change the configured ones. Writes
    ``--out`` (default ``MODEL/metrics_<dataset folder>.json``, or
    ``MODEL/metrics_rescored.json``) and prints the summary."""
    from teleguide.data.lerobot import write_atomic
    from teleguide.learn.score import score as run

    metrics, _ = run(model, dataset, labels, risk, false_alarm_target)
    name = "rescored" if dataset is None else Path(dataset).name
    target = out or model / f"metrics_{name}.json"
    text = dumps(metrics, indent=2) + "\n"  # missing values as null, as metrics.json
    write_atomic(target, lambda tmp: tmp.write_text(text))
    _print_summary(metrics)
    print(f"wrote {target}")


COMMANDS: dict[str, Callable[..., None]] = {
    "demo": demo,
    "teleop": teleop,
    "calibrate": calibrate,
    "tasks": tasks,
    "methods": methods,
    "collect": collect,
    "collect-hw": collect_hw,
    "inspect": inspect,
    "train": train,
    "score": score,
    "evaluate": evaluate,
    "sweep": sweep,
    "replay": replay,
}


def main(args: list[str] | None = None) -> None:
    """Entry point of the ``teleguide`` command."""
    argv = sys.argv[1:] if args is None else list(args)
    # ``collect --robot ...`` is the station's collection, a command of its own because the
    # simulated collection's config checks a simulated task and method as it is built.
    if argv[:1] == ["collect"] and any(a.split("=")[0] == "--robot" for a in argv[1:]):
        argv = ["collect-hw", *argv[1:]]
    try:
        tyro.extras.subcommand_cli_from_dict(COMMANDS, args=argv)
    except TeleguideError as error:
        print(f"error: {error}", file=sys.stderr)
        sys.exit(EXIT_REFUSED)


if __name__ == "__main__":
    main()
