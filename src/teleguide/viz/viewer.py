"""One recorded episode replayed in MuJoCo's passive viewer, kinematically.

No physics runs: each frame puts the follower world in the recorded pose (``qpos``
from the record, then ``mj_forward`` so that everything drawn follows) and the viewer
shows it at the dataset's rate. What a simulated dataset records is enough to rebuild
the pose whole:

- the arms' joint angles and each gripper's closure from ``observation.state`` (both
  fingers at the recorded closure times the stroke: the record keeps only their mean);
- from ``observation.environment_state``, each tracked body's world position and
  quaternion: a free-floating body takes them as its free joint's ``qpos``; a body on a
  single hinge or slide joint (``box_open``'s lid, ``pen_uncap``'s cap) gets the joint
  value that puts it there relative to its parent (the rotation about the hinge axis,
  the displacement along the slide axis); any other joint layout is refused;
- each goal site's world position, turned into its position on its parent body (goal
  sites are where a task's seed put the target, so the model's default is wrong).

A dataset of the real station has no ``observation.environment_state``: it replays the
arms only, in a world without the task's objects. A row that is not finite holds the
last finite pose of what it describes (a pose never jumps to a default mid-episode).

``mujoco.viewer`` is imported only in :func:`view`, which needs a display; the posing
(:class:`KinematicReplay`) needs none, so it can be tested headless.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path

import mujoco
import numpy as np

from teleguide.arms import SIDES
from teleguide.data.reader import Dataset, load_dataset
from teleguide.data.schema import ENVIRONMENT, STATE, state_names
from teleguide.errors import ConfigError, DatasetError
from teleguide.sim.scene import SceneConfig, build_follower_scene
from teleguide.sim.tasks import TASKS, get_task
from teleguide.sim.tasks.base import Task
from teleguide.viz.rerun_log import check_episode

# As plain ints: MuJoCo's enums do not compare equal to the model's numpy ints in tuples.
_FREE, _HINGE, _SLIDE = (
    int(mujoco.mjtJoint.mjJNT_FREE),
    int(mujoco.mjtJoint.mjJNT_HINGE),
    int(mujoco.mjtJoint.mjJNT_SLIDE),
)


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of wxyz quaternions (MuJoCo's)."""
    out = np.empty(4)
    mujoco.mju_mulQuat(out, np.asarray(a, np.float64), np.asarray(b, np.float64))
    return out


def _conj(q: np.ndarray) -> np.ndarray:
    out = np.empty(4)
    mujoco.mju_negQuat(out, np.asarray(q, np.float64))
    return out


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``v`` rotated by the unit quaternion ``q`` (MuJoCo's)."""
    out = np.empty(3)
    mujoco.mju_rotVecQuat(out, np.asarray(v, np.float64), np.asarray(q, np.float64))
    return out


def _hold_last(values: np.ndarray) -> np.ndarray | None:
    """(T, w) rows with every non-finite row replaced by the last finite one (rows before
    the first finite one take it); None when no row is finite."""
    valid = np.isfinite(values).all(axis=1)
    if valid.all():
        return values
    if not valid.any():
        return None
    first = int(np.argmax(valid))
    source = np.maximum.accumulate(np.where(valid, np.arange(len(values)), 0))
    source[:first] = first
    return values[source]


def _columns(
    names: Sequence[str] | None, wanted: Sequence[str], width: int, what: str, where: str
) -> np.ndarray:
    """Column index of each ``wanted`` name in a feature of ``width`` entries named
    ``names`` (positional when the dataset names none)."""
    if names is None:
        if width != len(wanted):
            raise DatasetError(f"{where}: {what} has {width} entries, expected {len(wanted)}")
        return np.arange(len(wanted))
    index = {n: i for i, n in enumerate(names)}
    missing = [n for n in wanted if n not in index]
    if missing:
        raise DatasetError(
            f"{where}: {what} has no {missing[:4]}{' ...' if len(missing) > 4 else ''}"
        )
    return np.array([index[n] for n in wanted])


class KinematicReplay:
    """The follower world of one episode, posed frame by frame from its record.

    All poses are solved when it is built (a refusal comes before any window opens);
    :meth:`pose` then only copies ``qpos`` and the goal sites and runs ``mj_forward``.
    ``task`` is None for a dataset without object poses (the station's): arms only.
    """

    def __init__(
        self,
        frames: Mapping[str, np.ndarray],
        fps: float,
        task: Task | None,
        state: Sequence[str] | None = None,
        environment: Sequence[str] | None = None,
        where: str = "episode",
    ) -> None:
        """``frames``: the episode's columns (``Dataset.episode``); ``state`` and
        ``environment``: the names of the ``observation.state`` and
        ``observation.environment_state`` entries, where the dataset gives them."""
        if STATE not in frames:
            raise DatasetError(f"{where}: no {STATE!r} feature to pose the arms from")
        recorded = np.asarray(frames[STATE], dtype=np.float64)
        length = len(recorded)
        if length == 0:
            raise DatasetError(f"{where}: no frames")
        # Recorded times (s), for pacing; k / fps where there are none or they are not finite.
        steady = np.arange(length) / fps
        stamps = np.asarray(frames.get("timestamp", steady), dtype=np.float64).reshape(-1)
        self.times = np.where(np.isfinite(stamps), stamps, steady)
        self.fps = float(fps)
        self.task = task
        add_objects = None if task is None else task.add_objects
        scene = build_follower_scene(SceneConfig(), add_objects=add_objects)
        self.model = scene.spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        mujoco.mj_resetDataKeyframe(m, self.data, 0)
        # Per arm and per gripper: (qpos addresses, (T, w) recorded values, or None
        # where no row is finite: the home keyframe's then stays).
        names = state_names()
        columns = _columns(state, names, recorded.shape[1], STATE, where)
        known_joints: set[int] = set()
        blocks: list[tuple[np.ndarray, np.ndarray | None]] = []
        for side in SIDES:
            handles = scene.arms[side]
            joints = [m.joint(j).id for j in handles.arm.joints]
            fingers = [m.joint(j).id for j in handles.gripper.joints]
            pos = [names.index(f"{side}_joint{j + 1}.pos") for j in range(len(joints))]
            blocks.append((m.jnt_qposadr[joints], _hold_last(recorded[:, columns[pos]])))
            grip = [names.index(f"{side}_gripper.pos")]
            closure = _hold_last(recorded[:, columns[grip]])
            if closure is not None:
                # The record keeps the fingers' mean slide over the stroke (the upper end
                # of the first finger's range, SimFollowerPair.get_observation): both
                # fingers go to that mean, unclipped, so the replay shows what was read.
                stroke = float(m.jnt_range[fingers[0], 1])
                closure = np.repeat(closure * stroke, len(fingers), axis=1)
            blocks.append((m.jnt_qposadr[fingers], closure))
            known_joints.update(joints + fingers)
        self._blocks = blocks
        self._bodies: list[tuple[int, int, np.ndarray | None]] = []  # (body, joint, pose)
        self._sites: list[tuple[int, np.ndarray | None]] = []  # (site, world positions)
        if task is not None:
            self._objects(task, frames, environment, known_joints, where)
        self.qpos = np.empty((length, m.nq))
        self.site_pos = np.empty((length, len(self._sites), 3))
        for k in range(length):
            self._solve(k)
            self.qpos[k] = self.data.qpos
            self.site_pos[k] = m.site_pos[[s for s, _ in self._sites]]

    def _objects(
        self,
        task: Task,
        frames: Mapping[str, np.ndarray],
        environment: Sequence[str] | None,
        known_joints: set[int],
        where: str,
    ) -> None:
        """Check the task's tracked bodies can be posed from the record; keep, per body
        and goal site, its recorded values with non-finite rows held."""
        if ENVIRONMENT not in frames:
            raise DatasetError(f"{where}: no {ENVIRONMENT!r} to pose {task.name}'s objects")
        m = self.model
        values = np.asarray(frames[ENVIRONMENT], dtype=np.float64)
        names = task.feature_names()
        columns = _columns(environment, names, values.shape[1], ENVIRONMENT, where)
        tracked = {m.body(b).id for b in task.tracked_bodies}
        for body_name in task.tracked_bodies:
            body = m.body(body_name)
            count = int(body.jntnum[0])
            joint = int(body.jntadr[0]) if count else -1
            kind = int(m.jnt_type[joint]) if count else None
            if count > 1 or (count == 1 and kind not in (_FREE, _HINGE, _SLIDE)):
                types = [mujoco.mjtJoint(int(t)).name for t in m.jnt_type[joint : joint + count]]
                raise ConfigError(
                    f"{task.name}: body {body_name!r} moves on joints {types}; a replay "
                    "poses only one free, hinge or slide joint per tracked body"
                )
            parent = int(m.body_parentid[body.id])
            while parent and parent not in tracked:  # the parent's pose must be recorded
                start, n = int(m.body_jntadr[parent]), int(m.body_jntnum[parent])
                if any(j not in known_joints for j in range(start, start + n)):
                    raise ConfigError(
                        f"{task.name}: body {body_name!r} hangs from {m.body(parent).name!r}, "
                        "which moves on joints nothing records"
                    )
                parent = int(m.body_parentid[parent])
            pose = [f"{body_name}.{a}" for a in ("x", "y", "z", "qw", "qx", "qy", "qz")]
            held = _hold_last(values[:, columns[[names.index(n) for n in pose]]])
            if held is not None:
                quat = held[:, 3:]
                held[:, 3:] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
            self._bodies.append((body.id, joint, held))
        depth = {}
        for body_id, _, _ in self._bodies:
            d, b = 0, body_id
            while b:
                d, b = d + 1, int(m.body_parentid[b])
            depth[body_id] = d
        self._bodies.sort(key=lambda entry: depth[entry[0]])  # parents before children
        for site_name in task.goal_sites:
            site = m.site(site_name).id
            xyz = [names.index(f"{site_name}.{a}") for a in ("x", "y", "z")]
            self._sites.append((site, _hold_last(values[:, columns[xyz]])))

    def _solve(self, k: int) -> None:
        """``self.data.qpos`` and the goal sites' ``model.site_pos`` of frame ``k``."""
        m, d = self.model, self.data
        for addresses, values in self._blocks:
            if values is not None:
                d.qpos[addresses] = values[k]
        for body, joint, pose in self._bodies:  # parents before children
            if pose is None or joint < 0:
                continue
            adr, kind = int(m.jnt_qposadr[joint]), int(m.jnt_type[joint])
            if kind == _FREE:
                d.qpos[adr : adr + 7] = pose[k]
                continue
            mujoco.mj_kinematics(m, d)  # the parent where this frame has put it
            parent = int(m.body_parentid[body])
            frame = _quat_mul(d.xquat[parent], m.body_quat[body])  # the joint's zero
            axis = m.jnt_axis[joint]
            if kind == _HINGE:
                rel = _quat_mul(_conj(frame), pose[k, 3:])
                angle = 2.0 * math.atan2(float(rel[1:] @ axis), float(rel[0]))
                low, high = m.jnt_range[joint] if m.jnt_limited[joint] else (0.0, 0.0)
                middle = 0.5 * (low + high)  # the turn nearest the middle of the range
                d.qpos[adr] = middle + (angle - middle + math.pi) % (2 * math.pi) - math.pi
            else:
                origin = d.xpos[parent] + _rotate(d.xquat[parent], m.body_pos[body])
                d.qpos[adr] = float(_rotate(_conj(frame), pose[k, :3] - origin) @ axis)
        if self._sites:
            mujoco.mj_kinematics(m, d)
            for site, xyz in self._sites:
                if xyz is not None:
                    parent = int(m.site_bodyid[site])
                    m.site_pos[site] = _rotate(_conj(d.xquat[parent]), xyz[k] - d.xpos[parent])

    def __len__(self) -> int:
        return len(self.qpos)

    def pose(self, k: int) -> None:
        """Put ``self.data`` in the pose of frame ``k`` (at rest: no velocities)."""
        if not 0 <= k < len(self):
            raise IndexError(f"frame {k} of an episode of {len(self)} frames")
        self.data.qpos[:] = self.qpos[k]
        self.data.qvel[:] = 0.0
        if self._sites:
            self.model.site_pos[[s for s, _ in self._sites]] = self.site_pos[k]
        mujoco.mj_forward(self.model, self.data)

    def frames(self) -> Iterator[tuple[float, mujoco.MjModel, mujoco.MjData]]:
        """(recorded time in s, model, data) of each frame in turn, ``data`` posed."""
        for k in range(len(self)):
            self.pose(k)
            yield float(self.times[k]), self.model, self.data

    @classmethod
    def from_dataset(cls, dataset: Dataset, episode: int) -> KinematicReplay:
        """The replay of episode ``episode`` of a loaded dataset."""
        check_episode(dataset, episode)
        features = dataset.features
        task = episode_task(dataset, episode) if ENVIRONMENT in features else None
        return cls(
            dataset.episode(episode),
            dataset.fps,
            task,
            state=features[STATE].get("names") if STATE in features else None,
            environment=features[ENVIRONMENT].get("names") if task is not None else None,
            where=f"{dataset.root}, episode {episode}",
        )


def episode_task(dataset: Dataset, episode: int) -> Task:
    """The simulated task of an episode: its ``task`` metadata (a registry name, as
    :mod:`teleguide.sim.collect` writes it), else its LeRobot task text matched against
    the registry's descriptions."""
    row = dataset.row(episode)
    name = row.get("task")
    if name in TASKS:
        return get_task(str(name))
    texts = [str(t) for t in row.get("tasks") or []]
    for candidate, cls in TASKS.items():
        if cls.description in texts:
            return get_task(candidate)
    shown = name if name is not None else (texts[0] if texts else "none recorded")
    raise DatasetError(
        f"{dataset.root}: episode {episode} is of task {shown!r}, which is not a simulated "
        f"task; the registry has {', '.join(TASKS)}"
    )


def has_display(environ: Mapping[str, str] | None = None, platform: str | None = None) -> bool:
    """Whether a window can open: an X11 or Wayland display is set, or this is macOS
    (which always has one; there the viewer also needs the ``mjpython`` launcher)."""
    environ = os.environ if environ is None else environ
    platform = sys.platform if platform is None else platform
    return platform == "darwin" or bool(environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY"))


def view(dataset_dir: Path | str, episode: int, speed: float = 1.0) -> int:
    """Replay episode ``episode`` of the dataset at ``dataset_dir`` in MuJoCo's passive
    viewer at ``speed`` times the recorded rate; after the last frame the window holds
    it until closed. Returns the number of frames shown (fewer if closed early).

    Checks for a display before anything else: without one it raises a one-line
    :class:`ConfigError` that points to a ``.rrd`` recording instead."""
    if not has_display():
        raise ConfigError(
            "no display for MuJoCo's viewer (DISPLAY and WAYLAND_DISPLAY are unset); write "
            f"a recording instead: teleguide replay {dataset_dir} --episode {episode} "
            f"--out {episode}.rrd"
        )
    if not (math.isfinite(speed) and speed > 0):
        raise ConfigError(f"speed must be finite and > 0; got {speed}")
    replay = KinematicReplay.from_dataset(load_dataset(dataset_dir), episode)
    from mujoco import viewer as mujoco_viewer  # GLFW: loaded only where a window can open

    replay.pose(0)
    try:
        viewer = mujoco_viewer.launch_passive(replay.model, replay.data)
    except RuntimeError as error:  # macOS outside mjpython, or a display GLFW cannot open
        message = " ".join(str(error).split())
        raise ConfigError(f"MuJoCo's viewer cannot open: {message}") from None
    shown = 0
    with viewer:
        start, t0 = time.perf_counter(), float(replay.times[0])
        for k in range(len(replay)):
            if not viewer.is_running():
                return shown
            delay = start + (float(replay.times[k]) - t0) / speed - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            with viewer.lock():
                replay.pose(k)
            viewer.sync()
            shown += 1
        while viewer.is_running():
            time.sleep(0.05)
    return shown
