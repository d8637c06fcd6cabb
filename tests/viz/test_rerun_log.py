"""teleguide replay: one recorded episode as a rerun recording, read back with rerun's
own reader; the refusals are one line."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from teleguide.arms import SIDES
from teleguide.cli import main
from teleguide.data.reader import load_dataset
from teleguide.errors import ConfigError, DatasetError
from teleguide.viz.rerun_log import TIMELINE, replay

rr = pytest.importorskip("rerun", reason="rerun-sdk (the viz extra) is not installed")
chunk = pytest.importorskip("rerun.chunk", reason="this rerun-sdk has no RrdReader")

CAMERAS = ("front", "left_wrist")
SIZE = (64, 48)  # width, height


def read_back(path: Path) -> dict[str, set[int]]:
    """Entity path -> the distinct times (ns) logged on the ``time`` timeline, by
    rerun's reader (which needs the footer a finished recording has)."""
    store = chunk.RrdReader(path).store()
    times: dict[str, set[int]] = {}
    for piece in store.stream().collect().stream():
        batch = piece.to_record_batch()
        if TIMELINE not in batch.schema.names:
            continue
        values = batch.column(TIMELINE).cast("int64").to_numpy(zero_copy_only=False)
        times.setdefault(str(piece.entity_path), set()).update(values.tolist())
    return times


def test_replay_logs_the_joints_torques_and_events_on_one_timeline(collected, tmp_path):
    out = replay(collected, 0, tmp_path / "0.rrd")
    assert out.is_file() and out.stat().st_size > 0
    assert out.read_bytes()[:4] == b"RRF2"  # rerun's file magic
    dataset = load_dataset(collected)
    length = int(dataset.row(0)["length"])
    times = read_back(out)
    for side in SIDES:
        for group in ("follower", "leader", "contact_torque", "leader_torque"):
            for joint in range(1, 8):
                path = f"/{side}/{group}/joint{joint}"
                assert len(times[path]) == length, path
    assert not any(p.startswith("/assist") or "tau_guide" in p for p in times)  # factr
    assert "/events" in times
    stamps = dataset.episode(0)["timestamp"].astype(np.float64)
    assert max(times["/left/follower/joint1"]) == pytest.approx(stamps[-1] * 1e9, abs=1e3)


def test_the_failure_frame_is_an_event_at_its_time(collected, tmp_path):
    dataset = load_dataset(collected)
    failed = [i for i, label in dataset.labels.items() if not label.success]
    if not failed:
        pytest.skip("the collection has no failed episode")
    index = failed[0]
    times = read_back(replay(collected, index, tmp_path / "f.rrd"))
    stamps = dataset.episode(index)["timestamp"].astype(np.float64)
    frame = dataset.labels[index].failure_at(len(stamps))
    expected = {round(stamps[frame] * 1e9), round(stamps[-1] * 1e9)}
    assert all(min(abs(t - e) for t in times["/events"]) < 1e3 for e in expected)


def test_an_unknown_episode_is_one_line_naming_the_range(collected, tmp_path):
    with pytest.raises(DatasetError, match=r"no episode 99; it has episodes 0\.\.2") as error:
        replay(collected, 99, tmp_path / "x.rrd")
    assert "\n" not in str(error.value)
    assert not (tmp_path / "x.rrd").exists()


def test_the_cli_writes_the_recording_and_refuses_in_one_line(collected, tmp_path, capsys):
    main(["replay", str(collected), "--episode", "1", "--out", str(tmp_path / "1.rrd")])
    assert (tmp_path / "1.rrd").stat().st_size > 0
    with pytest.raises(SystemExit) as code:
        main(["replay", str(tmp_path / "nothing"), "--episode", "0"])
    assert code.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err


def test_without_rerun_the_refusal_names_the_extra(collected, tmp_path, monkeypatch):
    import builtins

    real = builtins.__import__

    def refuse(name, *args, **kwargs):
        if name == "rerun" or name.startswith("rerun."):
            raise ImportError(name)
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", refuse)
    with pytest.raises(ConfigError, match=r'pip install -e "\.\[viz\]"'):
        replay(collected, 0, tmp_path / "x.rrd")


def test_the_cameras_are_logged(collection, gl, tmp_path):
    pytest.importorskip("av", reason="PyAV (the video extra) is not installed")
    from teleguide.sim.collect import collect

    root = tmp_path / "filmed"
    config = replace(collection, out=root, episodes=1, cameras=CAMERAS, image_size=SIZE)
    collect(config, progress=False)
    length = int(load_dataset(root).row(0)["length"])
    times = read_back(replay(root, 0, tmp_path / "0.rrd"))
    for camera in CAMERAS:
        assert len(times[f"/cameras/{camera}"]) == length, camera


def test_an_assisted_dataset_logs_q_g_and_the_guidance_torque():
    from teleguide.data.schema import features
    from teleguide.viz.rerun_log import scalar_entities

    paths = scalar_entities(features(None, assisted=True))
    assert paths["assist/q_norm"] == ("assist.q_norm", 0)
    assert paths["assist/g"] == ("assist.g", 0)
    assert {f"{s}/tau_guide/joint{j}" for s in SIDES for j in range(1, 8)} <= set(paths)
    assert paths["right/leader/trigger"][0] == "observation.state"
