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

# The packages whose code decides what happens in an episode.
EPISODE_PACKAGES = ("sim", "robot", "teleop", "assist")
MODEL_FILES = ("model.safetensors", "calibration.json")


@functools.cache
def code_fingerprint(root: Path | None = None) -> str:
    """12 hex digits of a hash over MuJoCo's version and the source of the episode
    packages under ``root`` (the installed ``teleguide`` by default)."""
    root = Path(teleguide.__file__).parent if root is None else Path(root)
    digest = hashlib.sha256(f"mujoco {mujoco.__version__}".encode())
    for package in EPISODE_PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            digest.update(path.relative_to(root).as_posix().encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:12]


def model_fingerprint(directory: Path | str | None) -> str:
    """12 hex digits of a hash over a checkpoint's weights and calibration; "" for none."""
    if directory is None:
        return ""
    digest = hashlib.sha256()
    for name in MODEL_FILES:
        digest.update((Path(directory) / name).read_bytes())
    return digest.hexdigest()[:12]
