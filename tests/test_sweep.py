"""The benchmark sweep (issue 17): the same result files with one local process and with a
local Ray of two workers, an interrupted sweep resumes, a failed job is listed and the
others kept.

The jobs are real: explorations (``benchmarks.run.explore``) on a tiny configuration (one
object, two seeds, two strategies, 2 + 2 probes, a 40-point evaluation set) and one seed of
simulated raw and cooked steak sessions (``benchmarks.run.session``, 2 + 2 probes).
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from benchmarks import run, sweep
from benchmarks.exploration import Job

ROOT = Path(__file__).resolve().parent.parent
OBJECT, SEEDS, STRATEGIES = "cooked_steak", (0, 1), ("paper", "random")
#: GP1 and GP2 probes of every job (a session's comparison needs 3 successful probes).
NUM1, NUM2 = 2, 2
#: One seed of simulated raw and cooked sessions beside the explorations.
SESSIONS = ("--sessions", "1")


def tiny_argv(out: Path, cache: Path, *extra: str) -> list[str]:
    return [
        "--quick",
        "--objects",
        OBJECT,
        "--strategies",
        *STRATEGIES,
        "--seeds",
        str(len(SEEDS)),
        "--num1",
        str(NUM1),
        "--num2",
        str(NUM2),
        "--spacing",
        "0.02",
        "--max-eval-points",
        "40",
        "--out",
        str(out / "results"),
        "--cache",
        str(cache),
        "--markdown",
        str(out / "BENCHMARKS.md"),
        *extra,
    ]


def result_files(out: Path) -> dict[str, bytes]:
    """The job result files of a run (timings left out), by name."""
    (folder,) = (out / "results" / "jobs").iterdir()
    return {
        p.name: p.read_bytes()
        for p in sorted(folder.glob("*.json"))
        if not p.name.endswith(".timing.json")
    }


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    """The camera clouds and truth sets, shared by every run of this module."""
    return tmp_path_factory.mktemp("sweep-cache")


@pytest.fixture(scope="module")
def one_worker(tmp_path_factory, cache) -> Path:
    out = tmp_path_factory.mktemp("one-worker")
    argv = tiny_argv(out, cache, *SESSIONS, "--workers", "1", "--backend", "processes")
    assert run.main(argv) == 0
    return out


def test_store_writes_whole_files_and_keeps_timings_apart(tmp_path):
    store = sweep.ResultStore(tmp_path)
    value = {"a": np.float64(1.5), "b": [math.nan, 2], sweep.TIMING: {"wall_s": 3.25}}
    back = store.save("k", value)
    assert back == {"a": 1.5, "b": [None, 2], sweep.TIMING: {"wall_s": 3.25}}
    assert store.load("k") == back
    assert json.loads((tmp_path / "k.json").read_text()) == {"a": 1.5, "b": [None, 2]}
    assert json.loads((tmp_path / "k.timing.json").read_text()) == {"wall_s": 3.25}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["k.json", "k.timing.json"]
    assert store.load("missing") is None


def test_one_worker_run_has_one_file_per_job(one_worker):
    files = result_files(one_worker)
    expected = {f"{OBJECT}-seed{s:02d}-{st}.json" for s in SEEDS for st in STRATEGIES}
    expected |= {"session-raw_steak-seed00.json", "session-cooked_steak-seed00.json"}
    assert set(files) == expected
    accuracy = json.loads((one_worker / "results" / "accuracy.json").read_text())
    assert [r["seed"] for r in accuracy["records"]] == list(SEEDS)
    for record in accuracy["records"]:
        assert set(record["strategies"]) == set(STRATEGIES)
        for s in STRATEGIES:
            assert len(record["strategies"][s]["step_s"]) == NUM1 + NUM2
    (report,) = json.loads((one_worker / "results" / "raw_vs_cooked.json").read_text())["reports"]
    n = NUM1 + NUM2
    assert report["seed"] == 0 and report["num_probes"] == [n, n]
    low, high = report["measured_interval"]
    assert 0 < low <= report["measured_ratio"] <= high and report["ideal_ratio"] > 0
    assert f"| 0 | {n}, {n} |" in (one_worker / "BENCHMARKS.md").read_text()


def test_two_ray_workers_write_the_same_files(one_worker, tmp_path, cache, monkeypatch):
    pytest.importorskip("ray")
    # Ray starts its workers at niceness +15 by default: beside any busy process they would get
    # ~3 % of a CPU and this test would take the better part of an hour; run them as this one.
    monkeypatch.setenv("RAY_worker_niceness", "0")
    argv = tiny_argv(tmp_path, cache, *SESSIONS, "--workers", "2", "--backend", "ray")
    assert run.main(argv) == 0
    assert result_files(tmp_path) == result_files(one_worker)
    report = json.loads((tmp_path / "results" / "run.json").read_text())
    assert (report["backend"], report["workers"]) == ("Ray", 2)


def test_an_interrupted_sweep_resumes(one_worker, tmp_path, cache):
    """SIGINT (Ctrl-C) after the first of one seed's two jobs, then the same command. The
    SIGINT goes to the sweep's process group, as a terminal's Ctrl-C does: its worker stops
    the second job too (sent to the driver alone, the worker finished that job first)."""
    argv = tiny_argv(tmp_path, cache, "--workers", "1", "--backend", "processes", "--seeds", "1")
    command = [sys.executable, "-m", "benchmarks.run", *argv]
    process = subprocess.Popen(
        command,
        cwd=ROOT,
        stderr=subprocess.PIPE,
        text=True,
        # Ctrl-C's default, even where this test runs with SIGINT ignored (a background job).
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        process_group=0,
    )
    jobs = tmp_path / "results" / "jobs"
    deadline = time.monotonic() + 600
    while not any(p for p in jobs.glob("*/*.json") if not p.name.endswith(".timing.json")):
        assert process.poll() is None, process.stderr.read()
        assert time.monotonic() < deadline, "no job finished in 10 minutes"
        time.sleep(0.2)
    os.killpg(process.pid, signal.SIGINT)
    _, stderr = process.communicate(timeout=600)
    assert process.returncode == 130, stderr
    assert "the same command goes on from them" in stderr
    done = result_files(tmp_path)
    assert len(done) == 1
    assert not [p for p in jobs.glob("*/.*")], "a temporary file was left behind"
    resumed = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr
    assert f"1/{len(STRATEGIES)}" in resumed.stderr
    seed0 = {k: v for k, v in result_files(one_worker).items() if "-seed00-" in k}
    assert result_files(tmp_path) == seed0


def test_a_failed_job_is_listed_and_the_others_kept(tmp_path, cache):
    truth = run._truth(OBJECT, {"spacing": 0.02}, cache, 40)
    tasks = [
        sweep.Task("good", run.explore, (Job(OBJECT, 0, ("paper",), NUM1, NUM2, cache), truth)),
        sweep.Task(
            "bad", run.explore, (Job("no_such_object", 0, ("paper",), NUM1, NUM2, cache), truth)
        ),
    ]
    backend = sweep.ProcessBackend(1)
    try:
        outcome = sweep.run_tasks(tasks, backend, sweep.ResultStore(tmp_path))
    finally:
        backend.close()
    assert list(outcome.failed) == ["bad"]
    assert "no_such_object" in outcome.failed["bad"]
    assert outcome.results[0]["object"] == OBJECT and outcome.results[1] is None
    assert (tmp_path / "good.json").is_file() and not (tmp_path / "bad.json").exists()
    again = sweep.run_tasks(tasks[:1], backend, sweep.ResultStore(tmp_path))
    assert again.skipped == 1 and again.results == outcome.results[:1]


def test_without_ray_the_jobs_run_in_local_processes(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)
    backend = sweep.open_backend("auto", 2)
    assert isinstance(backend, sweep.ProcessBackend) and backend.workers == 2
    assert "Ray is not installed" in capsys.readouterr().err
    with pytest.raises(ValueError, match=r"pip install -e '\.\[cluster\]'"):
        sweep.open_backend("ray", 2)
    with pytest.raises(ValueError, match="--address needs the Ray backend"):
        sweep.open_backend("processes", 2, address="head:6379")


def test_bad_worker_counts_are_refused(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        run.parse_args(tiny_argv(tmp_path, tmp_path, "--workers", "0"))
    assert exit_info.value.code == 2
    assert "--workers must be >= 1, got 0" in capsys.readouterr().err
    assert os.listdir(tmp_path) == []


class _SlowRay:
    """``ray`` whose local node misses Ray's 30 s startup timeout ``misses`` times."""

    def __init__(self, misses: int) -> None:
        self.misses, self.starts, self.shutdowns = misses, 0, 0

    def init(self, **_):
        self.starts += 1
        if self.starts <= self.misses:
            raise Exception("The current node timed out during startup. This could happen ...")

    def shutdown(self):
        self.shutdowns += 1

    def cluster_resources(self):
        return {"CPU": 2.0}

    def remote(self, **_):
        return lambda f: f


@pytest.mark.parametrize("misses", [1, sweep.RAY_STARTS])
def test_a_local_ray_that_starts_too_slowly_is_started_again(monkeypatch, capsys, misses):
    ray = _SlowRay(misses)
    monkeypatch.setitem(sys.modules, "ray", ray)
    if misses < sweep.RAY_STARTS:
        assert sweep.RayBackend(2).workers == 2
        assert (ray.starts, ray.shutdowns) == (2, 1)
        assert f"starting it again (2 of {sweep.RAY_STARTS})" in capsys.readouterr().err
    else:
        with pytest.raises(Exception, match="timed out during startup"):
            sweep.RayBackend(2)
        assert ray.starts == sweep.RAY_STARTS
