"""Episodes on a local Ray cluster of 2 CPUs: the process pool's dataset and trials, byte
for byte; a worker killed mid-episode redone from its seed; Ray refused in one line
without its extra."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import pytest
import ray

from teleguide.assist.guidance import GuidanceConfig
from teleguide.cli import main
from teleguide.data.reader import load_dataset
from teleguide.errors import ConfigError
from teleguide.eval.protocol import EvalConfig, evaluate
from teleguide.sim import workers
from teleguide.sim.collect import CollectConfig, collect

SEED = 40


@pytest.fixture(scope="module")
def local_ray():
    """A local Ray cluster of 2 CPUs for the module's tests, as --ray-address local starts."""
    workers.connect_ray("local", 2)
    yield
    ray.shutdown()


def _same_files(a: Path, b: Path) -> list[str]:
    """The files under ``a`` or ``b`` (relative paths) that the other lacks or holds
    other bytes in."""
    files = {p.relative_to(root) for root in (a, b) for p in root.rglob("*") if p.is_file()}
    return sorted(
        str(f)
        for f in files
        if not ((a / f).is_file() and (b / f).is_file())
        or (a / f).read_bytes() != (b / f).read_bytes()
    )


def _pool(tmp_path: Path, episodes: int) -> Path:
    out = tmp_path / "pool"
    collect(CollectConfig("peg_insert", episodes=episodes, seed=SEED, out=out, workers=2), False)
    return out


def test_collect_on_ray_writes_the_pools_dataset_and_resumes(local_ray, tmp_path):
    on_ray = tmp_path / "ray"
    flags = ["--task", "peg_insert", "--seed", str(SEED), "--workers", "2", "--out", str(on_ray)]
    main(["collect", *flags, "--episodes", "2", "--backend", "ray", "--ray-address", "local"])
    assert len(load_dataset(on_ray).episodes) == 2
    main(["collect", *flags, "--episodes", "3", "--backend", "ray"])  # resumes: one more
    assert _same_files(_pool(tmp_path, 3), on_ray) == []


def test_evaluate_on_ray_gives_the_pools_trials_with_the_model_put_once(
    local_ray, tiny_model, tmp_path, monkeypatch
):
    packed = []
    pack = workers._pack
    monkeypatch.setattr(workers, "_pack", lambda models: packed.append(models) or pack(models))
    models = tmp_path / "models"
    models.mkdir()
    (models / "peg_insert").symlink_to(tiny_model)
    config = EvalConfig(
        tasks=("peg_insert",),
        methods=("factr", "ours"),
        trials=3,
        models=models,
        time_limit=4.0,
        guidance=GuidanceConfig(direction="actor"),
        workers=2,
    )
    lines = {}
    for backend in ("pool", "ray"):
        out = tmp_path / backend
        evaluate(EvalConfig(**{**config.__dict__, "out": out, "backend": backend}), False)
        lines[backend] = sorted((out / "trials.jsonl").read_text().splitlines())
    assert len(lines["ray"]) == 6
    assert lines["ray"] == lines["pool"]
    assert packed == [[str(models / "peg_insert")]]  # once for the run's three trials of ours


def _busy_ray_workers() -> list[int]:
    """Processes running one of this run's Ray tasks (Ray titles them by the function)."""
    busy = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            command = Path(f"/proc/{pid}/cmdline").read_bytes()
        except OSError:
            continue
        if command.startswith(b"ray::_on_worker"):
            busy.append(int(pid))
    return busy


def test_a_worker_killed_mid_episode_is_retried_and_the_bytes_are_the_same(local_ray, tmp_path):
    killed: list[int] = []

    def kill_one_worker() -> None:
        deadline = time.monotonic() + 60.0
        while not killed and time.monotonic() < deadline:
            busy = _busy_ray_workers()
            if busy:
                time.sleep(0.3)  # well inside an episode (peg's run 1.5-3 s here)
                os.kill(busy[0], signal.SIGKILL)
                killed.append(busy[0])
            time.sleep(0.02)

    killer = threading.Thread(target=kill_one_worker, daemon=True)
    out = tmp_path / "killed"
    killer.start()
    collect(
        CollectConfig("peg_insert", episodes=4, seed=SEED, out=out, workers=2, backend="ray"),
        False,
    )
    killer.join()
    assert killed, "no Ray worker was seen running an episode"
    episodes = load_dataset(out).episodes
    assert [e["seed"] for e in episodes] == [SEED + i for i in range(4)]  # each once
    assert _same_files(_pool(tmp_path, 4), out) == []


def test_ray_without_its_extra_is_refused_in_one_line(monkeypatch):
    monkeypatch.setattr(workers, "ray_installed", lambda: False)
    for config in (CollectConfig, EvalConfig):
        args = {"task": "peg_insert"} if config is CollectConfig else {}
        with pytest.raises(ConfigError, match=r"the ray extra: pip install") as error:
            config(backend="ray", **args)  # type: ignore[arg-type]
        assert "\n" not in str(error.value)


def test_an_unknown_backend_names_the_choices():
    with pytest.raises(ConfigError, match=r"pool.*ray"):
        CollectConfig("peg_insert", backend="dask")  # type: ignore[arg-type]
