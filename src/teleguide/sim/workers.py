"""Where episodes run: in this process, a process pool on this machine, or a Ray cluster.

``collect``, ``evaluate`` and ``sweep`` hand their jobs (one episode or one trial each) to
:func:`results` and write what comes back themselves, with their own crash-safe writers:
an episode is a function of its job alone, so where it ran changes nothing in what is
written, and a cluster needs no shared file system.

On Ray (the ``ray`` extra), each job is a task that Ray retries when its worker dies (the
episode redone from its seed, the same bytes); the checkpoints the jobs name are put in
Ray's object store once and copied to each worker process once, and every result comes
back with its worker's code fingerprint, so a node that runs other code is refused rather
than mixed in. ``ray_address`` "auto" joins the cluster this machine belongs to (``ray
start``) or, when there is none, starts a local one with ``workers`` CPUs; "local" always
starts one; anything else is the address of a cluster to join.
"""

from __future__ import annotations

import atexit
import hashlib
import importlib.util
import multiprocessing as mp
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Literal, TypeVar, get_args

from teleguide.errors import ConfigError, check_name
from teleguide.sim.provenance import code_fingerprint

Backend = Literal["pool", "ray"]
BACKENDS: tuple[Backend, ...] = get_args(Backend)
# Ray reruns a task whose worker process died this many times before the run fails.
RAY_RETRIES = 3

Job = TypeVar("Job")
Result = TypeVar("Result")
# Rewrites a job to read its checkpoints from where this worker holds them: the job and
# {path as the driver named it: path on this worker}.
Relocate = Callable[[Any, Mapping[str, str]], Any]


def ray_installed() -> bool:
    """Whether Ray (the ``ray`` extra) can be imported."""
    return importlib.util.find_spec("ray") is not None


def check_backend(backend: str) -> None:
    """A one-line error for an unknown backend, or for Ray without the extra."""
    check_name("backend", backend, BACKENDS)
    if backend == "ray" and not ray_installed():
        raise ConfigError(
            "backend ray needs Ray, the ray extra: pip install -e '.[ray]' (make setup has it)"
        )


@contextmanager
def results(
    run: Callable[[Job], Result],
    jobs: Sequence[Job],
    workers: int,
    backend: Backend = "pool",
    ray_address: str = "auto",
    ordered: bool = True,
    models: Sequence[str] = (),
    relocate: Relocate | None = None,
) -> Iterator[Iterator[Result]]:
    """``run`` of each job, in the jobs' order (``ordered``) or as they finish, on
    ``workers`` processes of ``backend``; ``models`` are the checkpoint folders the jobs
    name, and ``relocate`` points a job at a worker's copy of them (Ray only: the pool's
    workers share this machine's files). Leaving the block stops what is still running."""
    check_backend(backend)
    if not jobs:  # a resumed run with nothing left starts no cluster
        yield iter(())
    elif backend == "ray":
        with _ray_results(run, jobs, workers, ray_address, ordered, models, relocate) as out:
            yield out
    elif workers == 1 or len(jobs) <= 1:
        yield map(run, jobs)
    else:
        pool = mp.get_context("spawn").Pool(min(workers, len(jobs)))
        try:
            yield pool.imap(run, jobs) if ordered else pool.imap_unordered(run, jobs)
        finally:
            pool.terminate()
            pool.join()


def connect_ray(address: str, workers: int) -> None:
    """Join (or start) the Ray cluster of ``address`` unless this process already has."""
    # Ray sends usage statistics unless told not to; a lab's runs send nothing.
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    import ray

    if ray.is_initialized():
        return
    # log_to_driver False: the progress bar stays readable (the workers' logs are Ray's).
    if address == "auto":
        try:
            ray.init(address="auto", log_to_driver=False)
            return
        except ConnectionError:  # no cluster on this machine: a local one, as for "local"
            pass
    if address in ("auto", "local"):
        # Ray runs its workers at niceness 15 by default, behind everything else on the
        # machine; a local cluster's run as the pool's processes do.
        ray.init(
            num_cpus=workers,
            include_dashboard=False,
            log_to_driver=False,
            _system_config={"worker_niceness": 0},
        )
        return
    try:
        ray.init(address=address, log_to_driver=False)
    except (ConnectionError, ValueError) as error:
        raise ConfigError(f"ray address {address!r}: {error}") from None


@contextmanager
def _ray_results(
    run: Callable[[Job], Result],
    jobs: Sequence[Job],
    workers: int,
    address: str,
    ordered: bool,
    models: Sequence[str],
    relocate: Relocate | None,
) -> Iterator[Iterator[Result]]:
    import ray

    connect_ray(address, workers)
    task: Any = ray.remote(max_retries=RAY_RETRIES)(_on_worker)
    # Inside a list, the reference reaches the worker unresolved: it fetches the
    # checkpoints only when it holds no copy of these bytes yet (a sweep's points share
    # one copy).
    files = _pack(models) if models else {}
    packed = [(_content_key(files), ray.put(files))] if models else []
    code = code_fingerprint()
    queue = enumerate(jobs)
    running: dict[Any, int] = {}  # a running task's reference -> its job's index
    # Finished out of order, held until those before them are taken (ordered).
    finished: dict[int, Result] = {}

    def submit() -> None:
        for i, job in queue:  # the next job, if any
            running[task.remote(run, job, relocate, packed)] = i
            return

    def gather() -> Iterator[Result]:
        # `workers` tasks at once, whatever the cluster's size: a new one as one ends.
        for _ in range(workers):
            submit()
        taken = 0
        while running or finished:
            if ordered and taken in finished:
                taken += 1
                yield finished.pop(taken - 1)
                continue
            (ref,), _ = ray.wait(list(running), num_returns=1)
            i = running.pop(ref)
            theirs, result = ray.get(ref)
            if theirs != code:
                raise ConfigError(
                    f"a Ray worker runs other teleguide code ({theirs}; this driver "
                    f"{code}): install this checkout on every node"
                )
            submit()
            if ordered:
                finished[i] = result
            else:
                yield result

    try:
        yield gather()
    finally:
        for ref in running:
            ray.cancel(ref, force=True)


def _pack(models: Sequence[str]) -> dict[str, dict[str, bytes]]:
    """Each checkpoint folder's files (its top level: the weights, calibration, risk and
    the models beside them), by the path the jobs name it by."""
    packed = {}
    for folder in dict.fromkeys(models):
        files = sorted(p for p in Path(folder).iterdir() if p.is_file())
        packed[folder] = {p.name: p.read_bytes() for p in files}
    return packed


def _content_key(packed: Mapping[str, Mapping[str, bytes]]) -> str:
    """A hash of the packed checkpoints, paths, names and bytes."""
    digest = hashlib.sha256()
    for folder, files in sorted(packed.items()):
        for name, data in sorted(files.items()):
            digest.update(f"{folder}/{name}:{len(data)}:".encode())
            digest.update(data)
    return digest.hexdigest()


# On a worker: its copies of the checkpoints, by the hash of their bytes.
_COPIES: dict[str, dict[str, str]] = {}


def _on_worker(
    run: Callable[[Job], Result], job: Job, relocate: Relocate | None, packed: list
) -> tuple[str, Result]:
    """One job on a Ray worker: its checkpoints from local copies; the worker's code
    fingerprint beside the result."""
    if packed and relocate is not None:
        job = relocate(job, _local_copies(*packed[0]))
    return code_fingerprint(), run(job)  # cached: computed once per process


def _local_copies(key: str, reference: Any) -> dict[str, str]:
    """{driver path: this worker's copy} of the checkpoints behind ``reference``, whose
    bytes hash to ``key``."""
    import ray

    if key not in _COPIES:
        root = Path(tempfile.mkdtemp(prefix="teleguide-models-"))
        atexit.register(shutil.rmtree, root, True)
        copies = {}
        for i, (folder, files) in enumerate(ray.get(reference).items()):
            local = root / str(i)
            local.mkdir()
            for name, data in files.items():
                (local / name).write_bytes(data)
            copies[folder] = str(local)
        _COPIES[key] = copies
    return _COPIES[key]
