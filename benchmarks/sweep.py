"""Independent benchmark tasks, run through Ray or local processes, results kept on disk.

A sweep is a list of :class:`Task`: a key made from the task's parameters, a module-level
function and its arguments. :func:`run_tasks` runs the tasks that have no result yet on a
backend (:class:`RayBackend`, a local Ray with one worker per core or an existing cluster, or
:class:`ProcessBackend`, local processes, used when Ray is not installed), shows a progress
bar, writes each result as soon as it arrives (the driver writes it, atomically, so a
worker on another node needs no shared disk), and returns the results in the tasks' order, so
nothing downstream depends on the scheduling. A task that raises is listed with its error and
the others go on; a sweep that was interrupted or had failures is re-run with the same
command, which skips the results already on disk.

Every worker runs with one BLAS/OpenMP thread (a worker per core, and the same floating-point
reductions whatever the worker count), so a result file does not depend on the backend or the
number of workers (``tests/test_sweep.py``).
"""

from __future__ import annotations

import contextlib
import dataclasses as dc
import hashlib
import json
import math
import multiprocessing
import os
import sys
import traceback
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

#: Thread counts of every worker's numerical libraries.
SINGLE_THREAD = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
}
#: What to install for the Ray backend.
RAY_EXTRA = "pip install -e '.[cluster]'"
#: Starts of a local Ray before its startup timeout is an error (:class:`RayBackend`).
RAY_STARTS = 3


@dc.dataclass(frozen=True)
class Task:
    """One independent unit of a sweep: ``fn(*args)``, identified by ``key`` (a file stem made
    from its parameters, so the same parameters always name the same result)."""

    key: str
    fn: Callable[..., Any]
    args: tuple = ()


@dc.dataclass
class Outcome:
    """What a sweep did: ``results`` in the tasks' order (None where a task failed),
    ``failed`` maps a key to its error, ``skipped`` counts results found on disk."""

    results: list[Any]
    failed: dict[str, str]
    skipped: int


def json_safe(value: Any) -> Any:
    """``value`` for JSON: NaN/inf become None, numpy scalars and arrays Python values."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple | np.ndarray):
        return [json_safe(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def digest(value: Any, length: int = 10) -> str:
    """A short stable hash of a JSON-able value (sorted keys), for keys and folder names."""
    text = json.dumps(json_safe(value), sort_keys=True)
    return hashlib.sha1(text.encode()).hexdigest()[:length]


def code_digest(root: Path, folders: tuple[str, ...]) -> str:
    """A hash of every source and model file under ``root/folder`` for each folder: results of
    one version of the code are never mixed with another's."""
    h = hashlib.sha1()
    for folder in folders:
        for path in sorted((root / folder).rglob("*")):
            if path.is_file() and path.suffix in {".py", ".sdf", ".yaml", ".obj", ".csv"}:
                h.update(str(path.relative_to(root)).encode())
                h.update(path.read_bytes())
    return h.hexdigest()[:10]


#: A result dict's entry of run-dependent timings: stored beside the result, in
#: ``<key>.timing.json``, so the result file itself depends on the parameters only.
TIMING = "timing"


class ResultStore:
    """One JSON file per finished task in ``folder``: ``<key>.json``, and its timings (a
    result dict's ``TIMING`` entry) in ``<key>.timing.json``; both written atomically
    (temporary file, fsync, rename; timings first), so a sweep killed at any moment leaves
    whole results only."""

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)

    def path(self, key: str) -> Path:
        return self.folder / f"{key}.json"

    def load(self, key: str) -> Any | None:
        """The stored result of ``key`` (with its timings), or None when there is none."""
        path = self.path(key)
        if not path.is_file():
            return None
        value = json.loads(path.read_text())
        timing = self.folder / f"{key}.timing.json"
        if isinstance(value, dict) and timing.is_file():
            value[TIMING] = json.loads(timing.read_text())
        return value

    def save(self, key: str, value: Any) -> Any:
        """Writes ``value``; returns it as read back (JSON's types: NaN becomes None), so a
        result is the same whether it was just computed or found on disk."""
        self.folder.mkdir(parents=True, exist_ok=True)
        value = json_safe(value)
        timing = value.pop(TIMING, None) if isinstance(value, dict) else None
        if timing is not None:
            self._write(f"{key}.timing.json", timing)
        self._write(f"{key}.json", value)
        return self.load(key)

    def _write(self, name: str, value: Any) -> None:
        tmp = self.folder / f".{name}.tmp"
        with tmp.open("w") as f:
            f.write(json.dumps(value, sort_keys=True, indent=1) + "\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.folder / name)


def _call(fn: Callable[..., Any], *args: Any) -> tuple[bool, Any]:
    """Runs one task in a worker: (True, result) or (False, its error in one line + the last
    frame), so a failure comes back as data, never as a lost worker."""
    try:
        return True, fn(*args)
    except Exception as error:  # a failed task is reported, the sweep goes on
        frame = traceback.extract_tb(error.__traceback__)[-1]
        where = f"{Path(frame.filename).name}:{frame.lineno}"
        return False, f"{type(error).__name__}: {error} ({where})"


class ProcessBackend:
    """``workers`` local processes (spawned, one thread each), kept from the first
    :meth:`run` to :meth:`close`, so the runs of one sweep (truth sets, then jobs) pay the
    workers' start (Python and the imports, seconds each) once."""

    name = "local processes"

    def __init__(self, workers: int) -> None:
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        self.workers = workers
        self._pool: ProcessPoolExecutor | None = None

    def share(self, value: Any) -> Any:
        """A handle a task argument can carry: the value itself (pickled per task)."""
        return value

    def _executor(self) -> ProcessPoolExecutor:
        if self._pool is None:
            context = multiprocessing.get_context("spawn")
            self._pool = ProcessPoolExecutor(self.workers, mp_context=context)
        return self._pool

    def run(self, tasks: list[Task]) -> Iterator[tuple[int, bool, Any]]:
        """(index into ``tasks``, ok, result or error) as the tasks finish."""
        if not tasks:
            return
        pool = self._executor()
        # Spawned workers start at a submit and take the environment of that moment.
        with _environment(SINGLE_THREAD):
            futures = {pool.submit(_call, t.fn, *t.args): i for i, t in enumerate(tasks)}
        pending = set(futures)
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    try:
                        ok, value = future.result()
                    except Exception as error:  # the worker process died
                        ok, value = False, f"{type(error).__name__}: {error}"
                        self.close()  # a broken pool runs nothing more: a new one next run
                    yield futures[future], ok, value
        finally:
            for future in pending:
                future.cancel()

    def close(self) -> None:
        """Ends the worker processes (after the tasks they are running)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


class RayBackend:
    """Ray: a local Ray with ``workers`` CPUs, or the cluster at ``address`` (``HOST:PORT``)
    with at most ``workers`` tasks at once (all of the cluster's CPUs when None). Every node
    needs hardprobe installed the same way (``make setup``)."""

    name = "Ray"

    def __init__(self, workers: int | None, address: str | None = None) -> None:
        import ray

        if workers is not None and workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        self._ray = ray
        runtime_env = {"env_vars": dict(SINGLE_THREAD)}
        if address is None:
            self._start_local(workers or os.cpu_count() or 1, runtime_env)
        else:
            ray.init(address=address, runtime_env=runtime_env, log_to_driver=False)
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.workers = min(workers, cpus) if workers else cpus
        self._remote = ray.remote(num_cpus=1, max_retries=0)(_call)

    def _start_local(self, cpus: int, runtime_env: dict) -> None:
        """A local Ray of ``cpus`` CPUs. Ray gives its node a fixed 30 s to register
        (``ray/_private/node.py``); on a busy machine that can pass (seen at load ~11 on 2
        cores), so a start that timed out is tried again, :data:`RAY_STARTS` times in all."""
        ray = self._ray
        for attempt in range(1, RAY_STARTS + 1):
            try:
                ray.init(
                    num_cpus=cpus,
                    include_dashboard=False,
                    runtime_env=runtime_env,
                    configure_logging=False,
                    log_to_driver=False,
                )
                return
            except Exception as error:
                if "timed out during startup" not in str(error) or attempt == RAY_STARTS:
                    raise
                ray.shutdown()
                print(
                    f"Ray's local node did not start in its 30 s (a busy machine?);"
                    f" starting it again ({attempt + 1} of {RAY_STARTS})",
                    file=sys.stderr,
                )

    def share(self, value: Any) -> Any:
        """A handle a task argument can carry: ``value`` put once in Ray's object store."""
        return self._ray.put(value)

    def run(self, tasks: list[Task]) -> Iterator[tuple[int, bool, Any]]:
        """(index into ``tasks``, ok, result or error) as the tasks finish, at most
        ``workers`` in flight."""
        ray = self._ray
        queue = list(enumerate(tasks))[::-1]
        running: dict = {}
        try:
            while queue or running:
                while queue and len(running) < self.workers:
                    i, task = queue.pop()
                    running[self._remote.remote(task.fn, *task.args)] = i
                (ref,), _ = ray.wait(list(running), num_returns=1)
                i = running.pop(ref)
                try:
                    ok, value = ray.get(ref)
                except Exception as error:  # the worker died (out of memory, node lost)
                    ok, value = False, f"{type(error).__name__}: {error}"
                yield i, ok, value
        finally:
            for ref in running:
                ray.cancel(ref, force=True)

    def close(self) -> None:
        self._ray.shutdown()


def open_backend(kind: str, workers: int | None, address: str | None = None):
    """The backend ``kind`` names: ``ray``, ``processes``, or ``auto`` (Ray when it is
    installed, else local processes with a message saying so)."""
    if kind not in {"auto", "ray", "processes"}:
        raise ValueError(f"unknown backend {kind!r}; expected auto, ray or processes")
    if kind == "processes":
        if address is not None:
            raise ValueError("--address needs the Ray backend")
        return ProcessBackend(workers or os.cpu_count() or 1)
    try:
        import ray  # noqa: F401
    except ImportError:
        if kind == "ray" or address is not None:
            raise ValueError(f"the Ray backend needs Ray: {RAY_EXTRA}") from None
        print(
            f"Ray is not installed ({RAY_EXTRA}): running the jobs in local processes",
            file=sys.stderr,
        )
        return ProcessBackend(workers or os.cpu_count() or 1)
    return RayBackend(workers, address)


def run_tasks(
    tasks: list[Task], backend, store: ResultStore | None = None, desc: str = "jobs"
) -> Outcome:
    """Runs the ``tasks`` whose result is not in ``store`` on ``backend`` and saves each
    result there as it arrives (``store`` None: results kept in memory only)."""
    keys = [t.key for t in tasks]
    if len(set(keys)) != len(keys):
        raise ValueError("task keys must be unique")
    results: list[Any] = [None] * len(tasks)
    todo = []
    for i, task in enumerate(tasks):
        stored = store.load(task.key) if store is not None else None
        if stored is None:
            todo.append(i)
        else:
            results[i] = stored
    failed: dict[str, str] = {}
    bar = tqdm(
        total=len(tasks),
        initial=len(tasks) - len(todo),
        desc=f"{desc} ({backend.name}, {backend.workers} workers)",
        unit="job",
        file=sys.stderr,
        dynamic_ncols=True,
        # A log file gets a line every 30 s instead of a redraw per job.
        mininterval=0.1 if sys.stderr.isatty() else 30.0,
    )
    with bar:
        for j, ok, value in backend.run([tasks[i] for i in todo]):
            task = tasks[todo[j]]
            if ok:
                results[todo[j]] = value if store is None else store.save(task.key, value)
            else:
                failed[task.key] = value
                bar.write(f"failed: {task.key}: {value}")
            bar.set_postfix(failed=len(failed))
            bar.update()
    return Outcome(results, failed, len(tasks) - len(todo))


@contextlib.contextmanager
def _environment(values: dict[str, str]) -> Iterator[None]:
    """``os.environ`` with ``values`` set for the duration (inherited by spawned workers)."""
    old = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
