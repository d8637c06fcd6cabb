"""What produced an episode or a trial, so that a resumed run never mixes in results from
other code or another model.

Collections and evaluations resume by skipping what is already on disk. That is only
sound if what is there came from the same simulation (tasks, operators, robots, methods,
assistance, MuJoCo) and, for assisted methods, the same checkpoint.
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

import mujoco

import teleguide
from teleguide.errors import CheckpointError

# The packages (and the one module of another) whose code decides what happens in an
# episode; the schema builds the observation the assistance reads.
EPISODE_SOURCES = (
    "sim",
    "robot",
    "teleop",
    "assist",
    "arms.py",
    "_indexing.py",
    "data/schema.py",
    "learn/export.py",  # the assisted methods' forward pass
    "learn/calibration.py",
)
MODEL_FILES = ("model.safetensors", "calibration.json")


@functools.cache
def code_fingerprint(root: Path | None = None) -> str:
    """12 hex digits of a hash over MuJoCo's version and the episode sources under
    ``root`` (the installed ``teleguide`` by default); a missing source counts as empty."""
    root = Path(teleguide.__file__).parent if root is None else Path(root)
    digest = hashlib.sha256(f"mujoco {mujoco.__version__}".encode())
    for source in EPISODE_SOURCES:
        paths = [root / source] if source.endswith(".py") else sorted((root / source).rglob("*.py"))
        for path in filter(Path.is_file, paths):
            digest.update(path.relative_to(root).as_posix().encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:12]


def model_fingerprint(directory: Path | str | None) -> str:
    """12 hex digits of a hash over a checkpoint's weights and calibration; "" for none."""
    if directory is None:
        return ""
    digest = hashlib.sha256()
    for name in MODEL_FILES:
        path = Path(directory) / name
        if not path.is_file():
            raise CheckpointError(f"{path}: file is missing")
        digest.update(path.read_bytes())
    return digest.hexdigest()[:12]
