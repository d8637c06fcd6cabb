"""Shared test helpers, and a small collected dataset for the data tests."""

from __future__ import annotations

import importlib.util
import json
import shutil
import sys
from pathlib import Path

import mujoco
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from teleguide.sim.collect import CollectConfig, collect


def warnings_raised(data: mujoco.MjData) -> dict[str, int]:
    """MuJoCo warnings with a non-zero count, by name."""
    return {
        mujoco.mjtWarning(i).name: int(w.number) for i, w in enumerate(data.warning) if w.number > 0
    }


def task_world(name: str, seed: int):
    """(task, model, data): a task's compiled follower scene at home, its objects placed
    by ``seed`` and the kinematics computed."""
    from teleguide.sim.scene import build_follower_scene
    from teleguide.sim.tasks import get_task

    task = get_task(name)
    model = build_follower_scene(add_objects=task.add_objects).spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    task.randomize(model, data, np.random.default_rng(seed))
    mujoco.mj_forward(model, data)
    return task, model, data


def assert_finite_state(data: mujoco.MjData) -> None:
    """Fail when any state variable is NaN or infinite."""
    for name in ("qpos", "qvel", "act", "qacc"):
        values = getattr(data, name)
        assert np.all(np.isfinite(values)), f"non-finite {name}"


# peg_insert with intermediate operators, seeds 1-3: seed 1 knocks the peg over.
COLLECTION = CollectConfig("peg_insert", operators="intermediate", episodes=3, seed=1)


@pytest.fixture(scope="session")
def collection() -> CollectConfig:
    """The collection behind ``collected`` (its ``out`` is not used)."""
    return COLLECTION


@pytest.fixture(scope="session")
def collected(tmp_path_factory):
    """Path of a collected dataset; copy it before changing anything in it."""
    root = tmp_path_factory.mktemp("collected") / "dataset"
    collect(CollectConfig(**{**COLLECTION.__dict__, "out": root}), progress=False)
    return root


@pytest.fixture
def dataset_copy(collected, tmp_path):
    """A private copy of the collected dataset."""
    root = tmp_path / "dataset"
    shutil.copytree(collected, root)
    return root


def tiny_learn_config(**changes):
    """Networks and batches small enough for a test to train in seconds."""
    from teleguide.learn.config import LearnConfig

    small = {
        "hidden": 32,
        "depth": 2,
        "n_uniform": 2,
        "n_perturbed": 2,
        "batch_size": 64,
        "heldout_fraction": 0.34,
        "chunk_steps": 20,
        "goal_value_steps": 20,
        "near_value_steps": 20,
    }
    return LearnConfig(**{**small, **changes})


@pytest.fixture(scope="session")
def tiny_learn():
    """:func:`tiny_learn_config` for the tests (a factory: pass the fields to change)."""
    return tiny_learn_config


@pytest.fixture(scope="session")
def tiny_model(collected, tmp_path_factory):
    """A checkpoint trained for a few updates on the collected dataset."""
    from teleguide.learn.train import train

    out = tmp_path_factory.mktemp("tiny_model")
    config = tiny_learn_config(steps=30, save_every=30)
    train(collected, out, config, progress=False)
    return out


def lerobot_style(root, lengths, state_key="observation.state", action_key="action"):
    """A LeRobot v3 dataset as another lab records it: random state and action of
    ``lengths`` frames per episode, all episodes in one file, a video feature, no
    outcomes (a labels file gives them); returns its state and action arrays."""
    (root / "meta" / "episodes" / "chunk-000").mkdir(parents=True)
    (root / "data" / "chunk-000").mkdir(parents=True)
    rng = np.random.default_rng(0)
    n = sum(lengths)
    episode = np.repeat(np.arange(len(lengths)), lengths)
    frame = np.concatenate([np.arange(k) for k in lengths])
    state = rng.normal(size=(n, 4)).astype(np.float32)
    action = rng.normal(size=(n, 2)).astype(np.float32)
    table = pa.table(
        {
            state_key: pa.array(list(state), pa.list_(pa.float32())),
            action_key: pa.array(list(action), pa.list_(pa.float32())),
            "timestamp": pa.array(frame / 10.0, pa.float32()),
            "frame_index": pa.array(frame, pa.int64()),
            "episode_index": pa.array(episode, pa.int64()),
            "index": pa.array(np.arange(n), pa.int64()),
            "task_index": pa.array(np.zeros(n, np.int64)),
        }
    )
    pq.write_table(table, root / "data" / "chunk-000" / "file-000.parquet")
    starts = np.cumsum([0, *lengths])
    pq.write_table(
        pa.table(
            {
                "episode_index": list(range(len(lengths))),
                "tasks": [["fold the towel"]] * len(lengths),
                "length": lengths,
                "data/chunk_index": [0] * len(lengths),
                "data/file_index": [0] * len(lengths),
                "dataset_from_index": starts[:-1].tolist(),
                "dataset_to_index": starts[1:].tolist(),
            }
        ),
        root / "meta" / "episodes" / "chunk-000" / "file-000.parquet",
    )
    pq.write_table(
        pa.table({"task_index": [0], "__index_level_0__": ["fold the towel"]}),
        root / "meta" / "tasks.parquet",
    )
    scalar = {"shape": [1], "names": None}
    info = {
        "codebase_version": "v3.0",
        "fps": 10,
        "total_episodes": len(lengths),
        "total_frames": n,
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "features": {
            state_key: {"dtype": "float32", "shape": [4], "names": None},
            action_key: {"dtype": "float32", "shape": [2], "names": None},
            "timestamp": {"dtype": "float32", **scalar},
            **{
                k: {"dtype": "int64", **scalar}
                for k in ("frame_index", "episode_index", "index", "task_index")
            },
            "observation.images.top": {"dtype": "video", "shape": [3, 8, 8], "names": None},
        },
    }
    (root / "meta" / "info.json").write_text(json.dumps(info))
    return state, action


EXAMPLES = Path(__file__).parents[1] / "examples"
BENCHMARKS = Path(__file__).parents[1] / "benchmarks"


def _load_script(folder: Path, name: str):
    """The script ``folder/name.py`` as a module."""
    spec = importlib.util.spec_from_file_location(name, folder / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def load_example():
    """A loader: ``load_example("actor_direction")`` is that script as a module."""
    return lambda name: _load_script(EXAMPLES, name)


@pytest.fixture
def load_benchmark():
    """A loader: ``load_benchmark("step_cost")`` is ``benchmarks/step_cost.py`` as a module."""
    return lambda name: _load_script(BENCHMARKS, name)


@pytest.fixture(scope="session")
def gl() -> str:
    """The offscreen GL backend the camera tests render with; they skip, saying why,
    only where none works."""
    from teleguide.errors import RenderError
    from teleguide.sim.cameras import gl_backend

    try:
        return gl_backend()
    except RenderError as error:
        pytest.skip(f"no offscreen GL backend works here: {error}")
