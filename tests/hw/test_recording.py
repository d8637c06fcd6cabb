"""Labelled episodes on the fake station: each one a whole session (alignment, ramp,
ordered shutdown), written as the simulation's columns without object poses, with the
operator's outcome and failure frame; discarded ones are not written, the quit key
stops with the dataset intact, and the terminal is given back as it was."""

import json
import os
import select
import termios
from types import SimpleNamespace

import numpy as np
import pytest

from teleguide.arms import SIDES
from teleguide.data.columns import frame_columns, stack_frames
from teleguide.data.reader import load_dataset
from teleguide.data.schema import CONTACT, ENVIRONMENT, INTERVENTION, STATE
from teleguide.errors import ConfigError, DatasetError
from teleguide.hw.dynamixel.config_dynamixel import DynamixelLeaderConfig
from teleguide.hw.labels import LabelKeys, TerminalLabels
from teleguide.hw.recording import RecordingConfig, record_episodes
from teleguide.hw.safety import Faults
from teleguide.hw.station import StationConfig
from teleguide.hw.testing.labels import Script, ScriptedLabels
from teleguide.hw.testing.station import IPS, fake_followers, fake_leaders
from teleguide.hw.xarm.config_xarm import XArmConfig
from teleguide.sim.backend import SimPlatform
from teleguide.teleop.gravity import GravityCompensation
from teleguide.teleop.session import Frame

pytest.importorskip("dynamixel_sdk")

DURATION = 0.2  # s: 100 servo ticks, 5 frames at 20 ticks a frame


@pytest.fixture(scope="module")
def platform():
    return SimPlatform()


def _parts(platform, order=None):
    """A fake station (config, followers, leaders, couplings, gravity), aligned at the
    start of every episode; the shutdown steps it takes are appended to ``order``."""
    faults = Faults()
    leader, buses = fake_leaders(faults)
    # The fake servos have no gravity, so the leaders' gravity compensation moves them:
    # before each episode the operator brings them back to the followers' pose.
    connect = leader.connect

    def realigned() -> None:
        for servo in (servo for bus in buses.values() for servo in bus.servos.values()):
            servo.position = servo.velocity = 0.0
        connect()

    leader.connect = realigned
    start = {s: platform.couplings[s].to_follower(np.zeros(7)) for s in SIDES}
    followers, _ = fake_followers(faults, start=start)
    config = StationConfig(
        leader=DynamixelLeaderConfig(arms=leader.config.arms, require_low_latency=False),
        follower=XArmConfig(ips=IPS),
        ramp=0.1,
    )
    if order is not None:
        for name, obj in (("leaders off", leader), ("followers stopped", followers)):
            inner = obj.disconnect
            obj.disconnect = lambda inner=inner, name=name: (order.append(name), inner())[1]
    lm = platform.leader_model
    dofs = {s: platform.dadr(lm, platform.leader_joints[s]) for s in SIDES}
    gravity = GravityCompensation(platform.gravity_model, dofs)
    return config, followers, leader, platform.couplings, gravity


def _record(platform, out, scripts, episodes, order=None, said=None):
    labels = ScriptedLabels(scripts)
    config = RecordingConfig(out=out, episodes=episodes, duration=DURATION, operator="ada")
    summary = record_episodes(
        config,
        *_parts(platform, order),
        labels=labels,
        say=(said.append if said is not None else lambda line: None),
    )
    return summary, labels


def test_success_failure_and_discard_make_a_dataset_of_two_that_trains(
    platform, tmp_path, tiny_learn
):
    from teleguide.learn.train import train

    order: list[str] = []
    scripts = [Script("s"), Script("f", during={2: "x"}), Script("d")]
    summary, labels = _record(platform, tmp_path / "ds", scripts, episodes=3, order=order)
    assert labels.episodes == 3
    assert order == ["leaders off", "followers stopped"] * 3  # every episode left in order
    dataset = load_dataset(tmp_path / "ds")
    assert dataset.validate() == {"data_files": 2, "frames": 10}
    assert [e["outcome"] for e in dataset.episodes] == ["success", "failure"]
    assert [e["length"] for e in dataset.episodes] == [100 // 20] * 2  # ticks / servo_per_policy
    assert dataset.labels[0].failure_frame is None and dataset.labels[1].failure_frame == 2
    failed = dataset.episodes[1]
    assert (failed["cause"], failed["failure_frame"], failed["seed"]) == ("operator", 2, -1)
    assert (failed["operator"], failed["method"]) == ("ada", "factr")
    assert failed["duration_s"] == pytest.approx(5 * 0.04)
    assert ENVIRONMENT not in dataset.features and ENVIRONMENT not in dataset.episode(0)
    frames = dataset.episode(1)
    assert frames[STATE].shape == (5, 60) and frames[CONTACT].shape == (5, 14)
    assert set(frames["next.reward"]) == {-1.0} and frames["next.done"][-1]
    assert summary["episodes"] == 2 and summary["discarded_this_run"] == 1
    assert json.loads((tmp_path / "ds" / "summary.json").read_text())["failures"] == 1

    # The learner holds out a share of each outcome, which takes two of each: one more
    # success and failure, appended by a second run on the folder.
    _record(platform, tmp_path / "ds", [Script("s"), Script("f")], episodes=2)
    config = tiny_learn(steps=4, save_every=4, log_every=2, observation_keys=(STATE, CONTACT))
    metrics = train(tmp_path / "ds", tmp_path / "model", config, progress=False)
    assert (tmp_path / "model" / "model.safetensors").is_file()
    assert "auroc_q" in metrics
    # With the default keys it observes what the station records (no object poses).
    train(tmp_path / "ds", tmp_path / "other", tiny_learn(steps=2), progress=False)
    saved = json.loads((tmp_path / "other" / "config.json").read_text())
    assert saved["dataset"]["observation_keys"] == [STATE, CONTACT]
    with pytest.raises(DatasetError, match=r"without object poses, observe observation\.state"):
        keys = (STATE, "observation.environment_state")
        train(tmp_path / "ds", tmp_path / "named", tiny_learn(steps=2, observation_keys=keys))


def test_keys_during_an_episode_mark_the_failure_and_end_it_and_quit_stops(platform, tmp_path):
    said: list[str] = []
    scripts = [
        Script(during={1: "x", 3: "F"}),  # failed at frame 1, ended at frame 3
        Script("zs", during={1: "q"}),  # ended at frame 1 and labelled: then no more
    ]
    summary, labels = _record(platform, tmp_path / "ds", scripts, episodes=5, said=said)
    assert labels.episodes == 2
    dataset = load_dataset(tmp_path / "ds")
    dataset.validate()
    assert [e["outcome"] for e in dataset.episodes] == ["failure", "success"]
    assert [e["length"] for e in dataset.episodes] == [4, 2]
    assert dataset.labels[0].failure_frame == 1
    assert "'z' is not a label: s success, f failure, d discard, q quit" in said
    assert summary["sessions_this_run"] == 2


def test_the_intervene_key_records_who_acted(platform, tmp_path):
    """An expert standing by presses i as it takes the leaders and again as it lets go:
    the frames from each press on are its, the episode counts its takeovers."""
    labels = ScriptedLabels([Script("s", during={1: "i", 3: "I"})])
    config = RecordingConfig(out=tmp_path / "ds", episodes=1, duration=DURATION, interventions=True)
    record_episodes(config, *_parts(platform), labels=labels, say=lambda line: None)
    dataset = load_dataset(tmp_path / "ds")
    dataset.validate()
    assert dataset.episode(0)[INTERVENTION].tolist() == [False, True, True, False, False]
    assert dataset.episodes[0]["takeovers"] == 1 and dataset.episodes[0]["outcome"] == "success"


def test_quit_at_the_label_keeps_the_dataset_and_a_second_run_appends(platform, tmp_path):
    _record(platform, tmp_path / "ds", [Script("s"), Script("q")], episodes=3)
    dataset = load_dataset(tmp_path / "ds")
    assert [e["outcome"] for e in dataset.episodes] == ["success"]
    summary, _ = _record(platform, tmp_path / "ds", [Script("f")], episodes=1)
    dataset = load_dataset(tmp_path / "ds")
    assert dataset.validate()["frames"] == 10
    assert [e["outcome"] for e in dataset.episodes] == ["success", "failure"]
    assert dataset.labels[1].failure_frame == 4  # no frame marked: the last one
    assert summary["episodes"] == 2


def test_a_simulated_dataset_is_not_appended_to(platform, tmp_path):
    from teleguide.data.schema import features
    from teleguide.data.writer import DatasetWriter

    DatasetWriter(tmp_path / "ds", 25, features(["cube.x"]))
    with pytest.raises(DatasetError, match="other features"):
        _record(platform, tmp_path / "ds", [Script("s")], episodes=1)


def test_the_station_columns_are_the_simulations():
    """The shared column code gives what the simulation's ``episode_frames`` gives."""
    from teleguide.sim.episode import episode_frames

    rng = np.random.default_rng(0)

    def group(keys):
        return {k: rng.normal(size=size) for k, size in keys}

    frames = [
        Frame(
            t=0.04 * i,
            leader=group([(f"{s}_{k}", n) for s in SIDES for k, n in _LEADER]),
            follower=group([(f"{s}_{k}", n) for s in SIDES for k, n in _FOLLOWER]),
            command=group([(f"{s}_{k}", n) for s in SIDES for k, n in _COMMAND]),
            leader_torque=group([(f"{s}_joint.effort", 7) for s in SIDES]),
        )
        for i in range(6)
    ]
    streams = {**stack_frames(frames), "environment_state": rng.normal(size=(6, 5))}
    for success in (True, False):
        episode = SimpleNamespace(frames=streams, outcome=SimpleNamespace(success=success))
        expected, got = episode_frames(episode), frame_columns(streams, success)
        assert list(got) == list(expected)
        for key in expected:
            np.testing.assert_array_equal(got[key], expected[key], err_msg=key)
    del streams["environment_state"]
    assert ENVIRONMENT not in frame_columns(streams, True)


_LEADER = (("joint.pos", 7), ("joint.vel", 7), ("gripper.pos", 1))
_FOLLOWER = (*_LEADER, ("joint.tau_ext", 7))
_COMMAND = (("joint.vel", 7), ("gripper.pos", 1))


def test_label_keys_and_settings_are_checked(tmp_path):
    with pytest.raises(ConfigError, match="six different keys"):
        LabelKeys(now="S")
    with pytest.raises(ConfigError, match="single printable"):
        LabelKeys(success="ss")
    with pytest.raises(ConfigError, match="episodes >= 1"):
        RecordingConfig(out=tmp_path, episodes=0)


def _ready(fd: int) -> None:
    assert select.select([fd], [], [], 10.0)[0], "the pseudo-terminal passed nothing on"


def test_the_terminal_reads_single_keys_and_is_restored_after_an_exception():
    try:
        leader_fd, follower_fd = os.openpty()
    except OSError as error:
        pytest.skip(f"no pseudo-terminal here: {error}")
    try:
        before = termios.tcgetattr(follower_fd)
        with (
            pytest.raises(RuntimeError, match="mid-collection"),
            TerminalLabels(follower_fd) as labels,
        ):
            assert not termios.tcgetattr(follower_fd)[3] & termios.ICANON  # cbreak
            os.write(leader_fd, b"sss")  # a held pedal's repeats
            _ready(follower_fd)
            labels.start_episode()
            assert labels.poll() is None  # dropped at the episode's start
            os.write(leader_fd, b"x")
            _ready(follower_fd)
            assert labels.poll() == "x"
            os.write(leader_fd, b"f")  # one key, no Enter
            assert labels.wait() == "f"
            raise RuntimeError("mid-collection")
        assert termios.tcgetattr(follower_fd) == before
    finally:
        os.close(leader_fd)
        os.close(follower_fd)


def test_labels_without_a_terminal_are_refused(tmp_path):
    read, write = os.pipe()
    try:
        labels = TerminalLabels(read)
        with pytest.raises(ConfigError, match="needs a terminal"):
            labels.__enter__()
        assert labels._saved is None  # nothing was changed, so nothing to restore
    finally:
        os.close(read)
        os.close(write)


@pytest.mark.parametrize(
    ("args", "said"),
    [
        (["--robot", "sim", "--station", "s.json"], "--robot xarm --leader dynamixel --station"),
        (["--leader", "sim", "--station", "s.json"], "--robot xarm --leader dynamixel --station"),
        ([], "--robot xarm --leader dynamixel --station FILE"),
        (["--station", "no.json"], "no.json: not a usable station file"),
        (["--station", "s.json", "--method", "telepathy"], "unknown leader law 'telepathy'"),
        (["--station", "s.json", "--skill", "wizard"], "unknown skill 'wizard'"),
        (["--station", "s.json", "--episodes", "0"], "episodes >= 1"),
    ],
)
def test_collect_hw_refuses_in_one_line(tmp_path, monkeypatch, capsys, args, said):
    from teleguide.cli import EXIT_REFUSED, main

    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exit_:
        main(["collect-hw", *args])
    assert exit_.value.code == EXIT_REFUSED
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith("error: ") and said in line
    assert not (tmp_path / "runs").exists()  # refused before the dataset's folder was made


def test_collect_hw_runs_the_station_with_the_terminals_keys(platform, tmp_path, monkeypatch):
    """The command wired to the fake station and a scripted terminal."""
    from dataclasses import replace

    import teleguide.cli as cli
    import teleguide.hw.labels as labels_module

    def parts(method, robot, leader, station):
        config, *rest = _parts(platform)
        return (replace(config, method=method), *rest)

    class Terminal(ScriptedLabels):
        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return None

    monkeypatch.setattr(cli, "_station_parts", parts)
    monkeypatch.setattr(labels_module, "TerminalLabels", lambda: Terminal([Script("f")] * 2))
    out = tmp_path / "ds"
    args = ["--station", "s.json", "--out", str(out), "--episodes", "2", "--duration", "0.2"]
    # ``collect --robot ...`` is the station's collection, ``collect-hw``.
    station = ["collect", "--robot", "xarm", "--leader", "dynamixel", *args]
    cli.main([*station, "--method", "gello", "--operator", "ada", "--skill", "novice"])
    dataset = load_dataset(out)
    assert [(e["method"], e["skill"], e["outcome"]) for e in dataset.episodes] == [
        ("gello", "novice", "failure")
    ] * 2
