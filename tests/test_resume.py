"""A resumed session is the uninterrupted one (issue 15): sessions killed with SIGKILL at random
moments, or stopped with SIGINT, then resumed, against one uninterrupted session with the same
seed: the same probe indices, targets (phase, direction, point), statuses and hardness.

The default tier runs one SIGKILL and one SIGINT; ``pytest -m soak tests/test_resume.py`` runs
the issue's 10 SIGKILLs and 5 SIGINTs (20.5 min at load average 6-8 on 2 cores). Hardness is
compared to a relative 1e-6 (measured: ~1e-9): the resumed run starts from the logged T0, the
arm's logged joints, the logged robot time and the load cell's sample count at that time, so
only the arm's residual motion at the cut (a restart is at rest) is left. Every wait is on a
file or the process; deadlines are minutes.
"""

from __future__ import annotations

import json
import math
import os
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from hardprobe.cli import main
from hardprobe.session_files import T0_NAME
from hardprobe.station.resume import earlier_segments

#: Two probes in each phase: a cut in phase 2 replays a phase-2 probe too.
ARGV = ["simulate", "--num1", "2", "--num2", "2", "--seed", "0", "--no-progress"]
HARDPROBE = [sys.executable, "-m", "hardprobe.cli"]
PATIENCE = 900.0
#: Relative tolerance of a resumed probe's hardness against the uninterrupted one's.
HARDNESS_RTOL = 1e-6


def _records(folder: Path) -> list[dict]:
    path = folder / "probes.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> tuple[list[dict], float]:
    """The records of an uninterrupted session, run by the CLI in this process (the
    interrupted ones need processes of their own to be killed), and its wall time per probe
    (s): the mean time between its logged probes, seen by a thread polling the log."""
    out = tmp_path_factory.mktemp("uninterrupted") / "session"
    log = out / "probes.jsonl"
    logged: list[float] = []  # when each probe's line appeared (time.monotonic)
    done = threading.Event()

    def watch():
        while not done.is_set():
            lines = log.read_text().count("\n") if log.exists() else 0
            logged.extend([time.monotonic()] * (lines - len(logged)))
            time.sleep(0.02)

    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    try:
        assert main([*ARGV, "--out", str(out)]) == 0
    finally:
        done.set()
        watcher.join(timeout=5)
    records = _records(out)
    assert len(logged) == len(records) >= 2
    return records, (logged[-1] - logged[0]) / (len(logged) - 1)


def interrupt_and_resume(
    folder: Path,
    sig: int,
    after: int,
    delay: float,
    written: str = "session.yaml",
) -> dict:
    """Starts the session ARGV, sends ``sig`` ``delay`` s after it logged ``after`` probes
    (0: after it wrote the file ``written``), resumes it; returns what happened."""
    out = folder / "session"
    process = subprocess.Popen(
        [*HARDPROBE, *ARGV, "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        limit = time.monotonic() + PATIENCE
        while not (out / written).exists() or len(_records(out)) < after:
            assert process.poll() is None, process.communicate()[1]
            assert time.monotonic() < limit, f"no {after} probes within {PATIENCE:.0f} s"
            time.sleep(0.005)
        deadline = time.monotonic() + delay
        while time.monotonic() < deadline and process.poll() is None:
            time.sleep(0.05)
        if process.poll() is None:
            os.kill(process.pid, sig)
        _, first_err = process.communicate(timeout=PATIENCE)
    finally:
        process.kill()
        process.wait(timeout=60)
    before = _records(out)
    resumed = subprocess.run(
        [*HARDPROBE, "simulate", "--resume", str(out), "--no-progress"],
        capture_output=True,
        text=True,
        timeout=PATIENCE,
    )
    return {
        "code": process.returncode,
        "first_err": first_err,
        "before": before,
        "resumed": resumed,
        "after": _records(out),
        "summary": json.loads((out / "summary.json").read_text()),
    }


def check_same_session(run: dict, expected: list[dict]) -> None:
    """The resumed folder holds the uninterrupted session's probes; the probes logged before
    the cut are kept byte for byte; the replay reproduced every logged target."""
    resumed = run["resumed"]
    assert resumed.returncode == 0, resumed.stderr
    assert "Traceback" not in resumed.stderr + run["first_err"]
    assert "replay:" not in resumed.stderr, resumed.stderr  # no ReplayWarning
    after = run["after"]
    assert after[: len(run["before"])] == run["before"], "a logged probe was changed"
    assert [r["index"] for r in after] == [r["index"] for r in expected]
    for got, want in zip(after, expected, strict=True):
        index = got["index"]
        for key in ("phase", "direction", "target", "status"):
            assert got[key] == want[key], f"probe {index}: {key} {got[key]} != {want[key]}"
        k, k0 = got["hardness_n_per_mm"], want["hardness_n_per_mm"]
        assert (k is None) == (k0 is None), f"probe {index}: hardness {k} != {k0}"
        if k is not None:
            assert math.isclose(k, k0, rel_tol=HARDNESS_RTOL), f"probe {index}: {k} != {k0}"
    summary = run["summary"]
    assert summary["probes"] == len(expected)
    segments = summary["segments"]
    assert math.isclose(summary["robot_time_s"], sum(s["robot_time_s"] for s in segments))
    assert segments[-1]["ended"] == "completed"


def resumes_to_the_uninterrupted_session(folder: Path, uninterrupted, sig: int, seed: int):
    """``sig`` at a random moment (seeded by ``seed``): a random number of probes logged (for
    SIGINT at least one, so the session is in its probing loop), then a random fraction of the
    uninterrupted session's wall time per probe into the next one (a fixed 0-8 s, from when a
    probe took 6-12 s, put the SIGKILL 0.2 s before the end of the last probe once probes took
    ~2.5 s, and would come after the end with a faster simulation); then ``--resume``. The
    folder must end as the uninterrupted session's."""
    expected, probe_wall = uninterrupted
    rng = random.Random(seed)
    after = rng.randrange(1 if sig == signal.SIGINT else 0, len(expected))
    delay = rng.uniform(0.0, 1.0) * probe_wall
    run = interrupt_and_resume(folder, sig, after, delay)
    name = signal.Signals(sig).name
    print(
        f"\n{name} {delay:.1f} s after probe {after}: exit {run['code']}, "
        f"{len(run['before'])} probes kept, {len(run['summary']['segments'])} runs"
    )
    if sig == signal.SIGINT:
        assert run["code"] in (130, 0), run["first_err"]
    check_same_session(run, expected)


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT], ids=["SIGKILL", "SIGINT"])
def test_an_interrupted_session_resumes_to_the_uninterrupted_one(sig, tmp_path, uninterrupted):
    resumes_to_the_uninterrupted_session(tmp_path, uninterrupted, sig, seed=int(sig))


@pytest.mark.soak
@pytest.mark.parametrize("case", range(10))
def test_ten_sigkills_at_random_moments(case, tmp_path, uninterrupted):
    resumes_to_the_uninterrupted_session(tmp_path, uninterrupted, signal.SIGKILL, 1000 + case)


@pytest.mark.soak
@pytest.mark.parametrize("case", range(5))
def test_five_sigints_at_random_moments(case, tmp_path, uninterrupted):
    resumes_to_the_uninterrupted_session(tmp_path, uninterrupted, signal.SIGINT, 2000 + case)


@pytest.mark.slow
def test_a_session_killed_after_t0_before_its_first_probe_resumes_to_the_uninterrupted_one(
    tmp_path, uninterrupted
):
    """SIGKILL the moment t0.npz exists (the first probe takes seconds more): the resumed
    session plans on the logged T0 from the same instants, so its probes are the uninterrupted
    one's, and summary.json counts the killed run."""
    run = interrupt_and_resume(tmp_path, signal.SIGKILL, 0, 0.0, written=T0_NAME)
    assert run["before"] == [], "the first probe was logged before the kill"
    check_same_session(run, uninterrupted[0])
    killed, last = run["summary"]["segments"]
    assert (killed["ended"], killed["probes_done"], killed["wall_time_s"]) == ("killed", 0, None)
    assert last["start_s"] == killed["end_s"]


# --- the session's runs in summary.json ----------------------------------------------------------
def _record(index: int, t_start: float, t_end: float, status: str = "ok") -> dict:
    return {"index": index, "status": status, "t_start": t_start, "t_end": t_end}


def test_killed_runs_count_to_their_last_probe_and_a_summary_keeps_the_rest(tmp_path):
    records = [_record(0, 0.0, 6.0), _record(1, 6.0, 12.0), _record(2, 12.0, 18.5)]
    # Killed after probe 1 (no summary), resumed from 12.0 (the sim's restart point), killed.
    (killed,) = earlier_segments(tmp_path, records)
    assert (killed["start_s"], killed["end_s"], killed["probes_done"]) == (0.0, 18.5, 3)
    assert killed["wall_time_s"] is None and killed["ended"] == "killed"
    # A run that ended by itself (its summary), then one killed on the real cell (time from 0).
    first = {**killed, "end_s": 12.0, "robot_time_s": 12.0, "probes_done": 2,
             "wall_time_s": 30.0, "ended": "interrupted"}  # fmt: skip
    (tmp_path / "summary.json").write_text(json.dumps({"segments": [first]}))
    records[2] = _record(2, 0.5, 7.0)
    got = earlier_segments(tmp_path, [*records, _record(3, 0.2, 5.0)])
    assert [(s["start_s"], s["end_s"], s["ended"]) for s in got] == [
        (0.0, 12.0, "interrupted"),
        (0.0, 7.0, "killed"),
        (0.0, 5.0, "killed"),
    ]
    assert sum(s["robot_time_s"] for s in got) == 24.0


def test_a_summary_that_does_not_match_the_log_is_not_used(tmp_path):
    (tmp_path / "summary.json").write_text('{"segments": [{"probes_done": 9}]}')
    assert [s["probes_done"] for s in earlier_segments(tmp_path, [_record(0, 0, 5)])] == [1]
    (tmp_path / "summary.json").write_text("garbage")
    (killed,) = earlier_segments(tmp_path, [])
    assert (killed["start_s"], killed["end_s"], killed["ended"]) == (0.0, 0.0, "killed")


def test_a_run_killed_before_its_first_probe_is_one_killed_run(tmp_path):
    (killed,) = earlier_segments(tmp_path, [])
    assert (killed["robot_time_s"], killed["probes_done"], killed["ended"]) == (0.0, 0, "killed")
    assert killed["wall_time_s"] is None
