"""Are two versions of the simulation the same, bit for bit? For speed work on the servo
path, which must not change a single episode.

``run`` plays a fixed set of episodes with the code on ``PYTHONPATH`` and saves every
frame array, every dataset column and each outcome to an ``.npz``; ``compare`` reports the
arrays that differ between two such files (by value and by bytes, so that -0.0 against
0.0 counts). The set: the four original tasks, each under ``factr``, ``gello``, ``vr`` and
``human`` (and ``ours``, ``blend``, ``ours_no_ff`` with ``--models DIR`` holding
``<task>/model.safetensors``), for a mixed operator of seed 0 and a novice of seed 1, plus
``factr`` with exploration torque and ``gello`` with a cue-yielding expert. ``--tasks``
plays the same set on other tasks (for a change to task code).

    PYTHONPATH=/tmp/old/src python benchmarks/exact_episodes.py run old.npz --models runs/models
    PYTHONPATH=src python benchmarks/exact_episodes.py run new.npz --models runs/models
    python benchmarks/exact_episodes.py compare old.npz new.npz
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

# Named, not read from the registry: tasks added later must not change the set.
TASKS = ("cup_handover", "pen_uncap", "box_open", "peg_insert")
ASSISTED = ("ours", "blend", "ours_no_ff")


def cases(
    models: Path | None, tasks: tuple[str, ...] = TASKS
) -> list[tuple[str, str, str, int, dict]]:
    """(task, method, operators, seed, run_episode keywords) of every episode played."""
    from teleguide.teleop.methods import ExplorationConfig

    methods = ("factr", "gello", "vr", "human") + (ASSISTED if models else ())
    out = []
    for task in tasks:
        for method in methods:
            extra = {"model": models / task} if method in ASSISTED and models else {}
            for seed, operators in ((0, "mixed"), (1, "novice")):
                out.append((task, method, operators, seed, extra))
        out.append((task, "factr", "mixed", 3, {"exploration": ExplorationConfig(std=0.15)}))
        out.append((task, "gello", "expert", 4, {"cue_yield": 0.5}))
    return out


def run(path: Path, models: Path | None, tasks: tuple[str, ...] = TASKS) -> None:
    """Play every case and save what it recorded."""
    from teleguide.sim.episode import episode_frames
    from teleguide.sim.rollout import run_episode

    arrays: dict[str, np.ndarray] = {}
    start = time.perf_counter()
    for task, method, operators, seed, extra in cases(models, tasks):
        episode = run_episode(task, method, operators, seed, **extra)
        tag = f"{task}/{method}/{operators}/{seed}/{'+'.join(sorted(extra))}"
        for key, value in episode.frames.items():
            arrays[f"{tag}|frame|{key}"] = np.asarray(value)
        for key, value in episode_frames(episode).items():
            arrays[f"{tag}|column|{key}"] = np.asarray(value)
        meta = {"summary": episode.summary(), "effort": episode.operator_effort}
        arrays[f"{tag}|meta"] = np.array(json.dumps(meta, sort_keys=True, default=repr))
        print(f"{tag}: {episode.outcome.cause} at {episode.outcome.time:.2f} s", flush=True)
    np.savez(path, **arrays)
    print(f"saved {len(arrays)} arrays to {path} in {time.perf_counter() - start:.0f} s")


def compare(a: Path, b: Path) -> bool:
    """Print and return whether every array of ``a`` and ``b`` is the same, bytes too."""
    first, second = np.load(a), np.load(b)
    keys_a, keys_b = set(first.files), set(second.files)
    differing = sorted(keys_a ^ keys_b)
    for key in sorted(keys_a & keys_b):
        x, y = first[key], second[key]
        same = x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes()
        if not same:
            differing.append(key)
    print(f"{len(keys_a & keys_b)} arrays in both, {len(differing)} differing")
    for key in differing[:40]:
        print(f"  differs: {key}")
    return not differing


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)
    play = commands.add_parser("run", help="play the episodes, save an .npz")
    play.add_argument("out", type=Path)
    play.add_argument("--models", type=Path, help="checkpoints, MODELS/<task>/")
    play.add_argument("--tasks", nargs="+", default=list(TASKS), help="default: the four")
    check = commands.add_parser("compare", help="compare two .npz files")
    check.add_argument("a", type=Path)
    check.add_argument("b", type=Path)
    args = parser.parse_args()
    if args.command == "run":
        run(args.out, args.models, tuple(args.tasks))
    else:
        sys.exit(0 if compare(args.a, args.b) else 1)


if __name__ == "__main__":
    main()
