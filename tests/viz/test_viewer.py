"""teleguide replay --viewer: the recorded pose rebuilt in the follower world, frame by
frame, headless (the window itself needs a display, so MuJoCo's viewer is faked)."""

from __future__ import annotations

import sys
from contextlib import contextmanager
from dataclasses import replace

import mujoco
import mujoco.viewer
import numpy as np
import pytest

from teleguide.arms import SIDES
from teleguide.data.reader import load_dataset
from teleguide.data.schema import ENVIRONMENT, STATE
from teleguide.errors import ConfigError, DatasetError
from teleguide.sim.collect import CollectConfig, collect
from teleguide.sim.tasks import CupHandover, get_task
from teleguide.viz.viewer import KinematicReplay, episode_task, has_display, view

# One expert episode each (a few seconds): box_open's lid is on a hinge, pen_uncap's cap
# on a slide, and cup_handover has a goal site.
TASKS = ("box_open", "pen_uncap", "cup_handover")


@pytest.fixture(scope="module", params=TASKS)
def recorded(request, tmp_path_factory):
    """(dataset folder, loaded dataset) of one collected episode of a task."""
    root = tmp_path_factory.mktemp(request.param) / "dataset"
    collect(
        CollectConfig(request.param, operators="expert", episodes=1, seed=0, out=root),
        progress=False,
    )
    return root, load_dataset(root)


def unit(q: np.ndarray) -> np.ndarray:
    return q / np.linalg.norm(q)


def test_every_frame_is_the_recorded_pose(recorded):
    _, dataset = recorded
    replay = KinematicReplay.from_dataset(dataset, 0)
    frames = dataset.episode(0)
    state = frames[STATE].astype(np.float64)
    env = frames[ENVIRONMENT].astype(np.float64)
    names = dataset.features[STATE]["names"]
    task = get_task(dataset.row(0)["task"])
    assert replay.task is not None and replay.task.name == task.name
    m = replay.model
    assert len(replay) == len(state)
    for k, (t, model, data) in enumerate(replay.frames()):
        assert model is m and t == pytest.approx(float(frames["timestamp"][k]))
        for side in SIDES:
            for j in range(7):
                adr = m.jnt_qposadr[m.joint(f"{side}_joint{j + 1}").id]
                expected = state[k, names.index(f"{side}_joint{j + 1}.pos")]
                assert data.qpos[adr] == pytest.approx(expected, abs=1e-6)
            fingers = [m.jnt_qposadr[m.joint(f"{side}_finger_{f}_joint").id] for f in ("a", "b")]
            stroke = m.jnt_range[m.joint(f"{side}_finger_a_joint").id, 1]
            closure = data.qpos[fingers].mean() / stroke
            assert closure == pytest.approx(state[k, names.index(f"{side}_gripper.pos")], abs=1e-6)
        i = 0
        for body in task.tracked_bodies:
            b = m.body(body).id
            np.testing.assert_allclose(data.xpos[b], env[k, i : i + 3], atol=1e-4)
            q, r = data.xquat[b], unit(env[k, i + 3 : i + 7])
            assert min(np.abs(q - r).max(), np.abs(q + r).max()) < 1e-4, (body, k)
            i += 7
        for site in task.goal_sites:
            np.testing.assert_allclose(data.site(site).xpos, env[k, i : i + 3], atol=1e-4)
            i += 3
    # The jointed bodies really moved in these episodes (the check is not vacuous).
    if task.name == "box_open":
        hinge = m.jnt_qposadr[m.joint("lid_hinge").id]
        assert replay.qpos[:, hinge].max() > 1.0  # rad: the lid went open
    if task.name == "pen_uncap":
        slide = m.jnt_qposadr[m.joint("cap_slide").id]
        assert replay.qpos[:, slide].max() > 0.03  # m: the cap came off


def test_non_finite_rows_hold_the_last_finite_pose(recorded):
    _, dataset = recorded
    frames = {k: v.astype(np.float64) for k, v in dataset.episode(0).items()}
    clean = KinematicReplay.from_dataset(dataset, 0)
    frames[STATE][[0, 5, 6]] = np.nan  # a leading row takes the first finite one
    frames[ENVIRONMENT][7, :3] = np.inf
    replay = KinematicReplay(
        frames,
        dataset.fps,
        episode_task(dataset, 0),
        state=dataset.features[STATE]["names"],
        environment=dataset.features[ENVIRONMENT]["names"],
    )
    np.testing.assert_array_equal(replay.qpos[[0, 5, 6]][:, :18], clean.qpos[[1, 4, 4]][:, :18])
    assert np.isfinite(replay.qpos).all() and np.isfinite(replay.site_pos).all()
    replay.pose(7)
    body = replay.model.body(replay.task.tracked_bodies[0]).id
    clean.pose(6)
    np.testing.assert_allclose(replay.data.xpos[body], clean.data.xpos[body], atol=1e-9)


def test_an_unknown_episode_names_the_span(recorded):
    _, dataset = recorded
    with pytest.raises(DatasetError, match=r"no episode 7; it has episodes 0\.\.0") as error:
        KinematicReplay.from_dataset(dataset, 7)
    assert "\n" not in str(error.value)


def test_a_task_outside_the_registry_lists_the_registry(recorded):
    _, dataset = recorded
    row = {**dataset.row(0), "task": "juggle", "tasks": ["juggle three balls"]}
    other = replace(dataset, episodes=[row])
    with pytest.raises(DatasetError, match=r"'juggle'.*registry has cup_handover, pen_uncap"):
        KinematicReplay.from_dataset(other, 0)
    # Without the name, the LeRobot task text finds the task.
    row = {k: v for k, v in dataset.row(0).items() if k != "task"}
    assert episode_task(replace(dataset, episodes=[row]), 0).name == dataset.row(0)["task"]


def test_a_dataset_without_object_poses_poses_the_arms_only(recorded):
    _, dataset = recorded
    info = {**dataset.info, "features": dict(dataset.info["features"])}
    del info["features"][ENVIRONMENT]
    station = replace(dataset, info=info, episodes=[{**dataset.row(0), "task": "bimanual"}])
    replay = KinematicReplay.from_dataset(station, 0)
    assert replay.task is None and replay.model.nq == 2 * 9  # two arms with two fingers each
    full = KinematicReplay.from_dataset(dataset, 0)
    for side in SIDES:
        a = full.model.jnt_qposadr[full.model.joint(f"{side}_joint1").id]
        b = replay.model.jnt_qposadr[replay.model.joint(f"{side}_joint1").id]
        np.testing.assert_array_equal(full.qpos[:, a : a + 9], replay.qpos[:, b : b + 9])


class BallCup(CupHandover):
    """A cup on a ball joint: a layout the replay cannot solve from a pose."""

    name = "ball_cup"
    tracked_bodies = ("ball_cup",)
    goal_sites = ()
    goal_frames = ()

    def add_objects(self, spec, scene):
        body = spec.worldbody.add_body(name="ball_cup", pos=[0.4, 0, 0.8])
        body.add_joint(name="ball", type=mujoco.mjtJoint.mjJNT_BALL)
        body.add_geom(size=[0.02, 0, 0], mass=0.1)


def test_other_joint_layouts_are_refused():
    frames = {STATE: np.zeros((2, 60)), ENVIRONMENT: np.zeros((2, 7))}
    with pytest.raises(ConfigError, match=r"'ball_cup' moves on joints .*BALL"):
        KinematicReplay(frames, 25, BallCup())


def test_without_a_display_view_points_to_a_recording(recorded, monkeypatch):
    root, _ = recorded
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    with pytest.raises(ConfigError, match=r"--episode 0 --out 0\.rrd") as error:
        view(root, 0)
    assert "\n" not in str(error.value)
    assert not has_display({}, "linux") and has_display({"WAYLAND_DISPLAY": "w"}, "linux")
    assert has_display({}, "darwin") and not has_display({"DISPLAY": ""}, "linux")


class FakeViewer:
    """What ``view`` uses of MuJoCo's passive viewer; its window closes after ``frames``
    syncs."""

    def __init__(self, model, data, frames: int) -> None:
        self.model, self.data, self.frames = model, data, frames
        self.poses: list[np.ndarray] = []
        self.closed = False

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.closed = True  # view leaves the window's context: it is closed

    def is_running(self) -> bool:
        return len(self.poses) < self.frames

    @contextmanager
    def lock(self):
        yield

    def sync(self) -> None:
        self.poses.append(self.data.qpos.copy())


def test_view_syncs_every_recorded_pose(recorded, monkeypatch):
    root, dataset = recorded
    monkeypatch.setenv("DISPLAY", ":99")
    length = int(dataset.row(0)["length"])
    opened: list[FakeViewer] = []

    def launch_passive(model, data, frames=length):
        opened.append(FakeViewer(model, data, frames))
        return opened[-1]

    monkeypatch.setattr(mujoco.viewer, "launch_passive", launch_passive)
    assert view(root, 0, speed=1e6) == length
    expected = KinematicReplay.from_dataset(dataset, 0).qpos
    np.testing.assert_array_equal(np.array(opened[0].poses), expected)
    assert opened[0].closed
    # A window closed early stops the replay there.
    monkeypatch.setattr(mujoco.viewer, "launch_passive", lambda m, d: launch_passive(m, d, 5))
    assert view(root, 0, speed=1e6) == 5
    with pytest.raises(DatasetError, match="no episode 3"):
        view(root, 3)
    with pytest.raises(ConfigError, match="speed"):
        view(root, 0, speed=0.0)


def test_a_viewer_that_cannot_open_is_one_line(recorded, monkeypatch):
    root, _ = recorded
    monkeypatch.setenv("DISPLAY", ":99")

    def refuse(model, data):
        raise RuntimeError(
            "`launch_passive` requires that the Python script be run under\n`mjpython` on macOS"
        )

    monkeypatch.setattr(mujoco.viewer, "launch_passive", refuse)
    with pytest.raises(ConfigError, match=r"viewer cannot open: .*mjpython") as error:
        view(root, 0)
    assert "\n" not in str(error.value)


def test_the_cli_viewer_without_a_display_is_one_line(recorded, monkeypatch, capsys):
    from teleguide.cli import main

    root, _ = recorded
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    with pytest.raises(SystemExit) as code:
        main(["replay", str(root), "--episode", "0", "--viewer"])
    assert code.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "no display" in err and "\n" not in err
