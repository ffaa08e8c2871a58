"""Ctrl-C during ``hardprobe simulate`` (issue 15), in a subprocess sent real SIGINTs: the probe
in progress finishes, the outputs are written, the resume command is printed and the exit code
is 130; a second Ctrl-C stops at once and keeps the completed probes.

Every wait is on a file event (a line in ``probes.jsonl`` or the session's stdout, or the
process ending), with deadlines of minutes: the machine may be heavily loaded.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hardprobe.cli import main
from hardprobe.map_ply import read_hardness_map_ply

#: Two GP1 probes and one GP2 probe: the SIGINT comes after the first, the probe then in
#: progress finishes, and at least one is left for the resume.
NUM1, NUM2 = 2, 1
#: Generous bound (s) for any one wait: Drake's start plus a few probes on a busy machine.
PATIENCE = 900.0
HARDPROBE = [sys.executable, "-m", "hardprobe.cli"]


def start_session(out: Path) -> tuple[subprocess.Popen, Path, Path]:
    """``hardprobe simulate`` on the default object into ``out``; stdout and stderr to files."""
    stdout, stderr = out.parent / "stdout.txt", out.parent / "stderr.txt"
    argv = ["simulate", "--num1", str(NUM1), "--num2", str(NUM2), "--out", str(out)]
    process = subprocess.Popen(
        [*HARDPROBE, *argv, "--no-progress"],
        stdout=stdout.open("w"),
        stderr=stderr.open("w"),
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    return process, stdout, stderr


def wait_for(process: subprocess.Popen, ready, what: str) -> None:
    """Polls until ``ready()``; fails if the session ends first or PATIENCE passes."""
    deadline = time.monotonic() + PATIENCE
    while not ready():
        assert process.poll() is None, f"the session ended before {what}"
        if time.monotonic() > deadline:
            pytest.fail(f"no {what} within {PATIENCE:.0f} s")
        time.sleep(0.2)


def lines(path: Path) -> list[str]:
    return path.read_text().splitlines() if path.exists() else []


def interrupted_session(tmp_path: Path, probes: int, signals: int) -> tuple[int, str, str, Path]:
    """Sends SIGINT once ``probes`` probes are logged, then (for ``signals`` == 2) again once
    the session says it is finishing the probe; returns exit code, stdout, stderr, folder."""
    out = tmp_path / "session"
    process, stdout, stderr = start_session(out)
    try:
        wait_for(process, lambda: len(lines(out / "probes.jsonl")) >= probes, f"{probes} probes")
        process.send_signal(signal.SIGINT)
        if signals == 2:
            wait_for(
                process,
                lambda: "finishing the current probe" in stdout.read_text(),
                "reaction to the first Ctrl-C",
            )
            process.send_signal(signal.SIGINT)
        code = process.wait(timeout=PATIENCE)
    finally:
        process.kill()
        process.wait(timeout=60)
    return code, stdout.read_text(), stderr.read_text(), out


def check_interrupted_folder(out: Path, probes: int) -> list[dict]:
    """``probes`` or ``probes + 1`` complete records, indexed from 0, and the other outputs."""
    records = [json.loads(line) for line in lines(out / "probes.jsonl")]
    assert probes <= len(records) <= probes + 1
    assert [r["index"] for r in records] == list(range(len(records)))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["probes"] == len(records)
    ply = read_hardness_map_ply(out / "hardness_map.ply")
    assert len(ply["points"]) > 100
    assert (out / "probes.csv").exists() and (out / "figure.png").exists()
    return records


@pytest.mark.slow
def test_ctrl_c_finishes_the_probe_writes_the_outputs_and_resumes(tmp_path):
    code, stdout, stderr, out = interrupted_session(tmp_path, probes=1, signals=1)
    assert code == 130, stderr
    assert "Traceback" not in stderr, stderr
    assert "stopped" not in stdout.splitlines()
    before = check_interrupted_folder(out, 1)
    resume = next(line for line in stdout.splitlines() if "--resume" in line)
    command = resume[resume.index("hardprobe ") :].split()
    assert command == ["hardprobe", "simulate", "--resume", str(out)]

    # The printed command, run by the CLI in this process.
    assert main([*command[1:], "--no-progress"]) == 0
    records = [json.loads(line) for line in lines(out / "probes.jsonl")]
    assert [r["index"] for r in records] == list(range(NUM1 + NUM2))
    assert records[: len(before)] == before, "a completed probe was changed or re-probed"
    assert json.loads((out / "summary.json").read_text())["probes"] == NUM1 + NUM2


@pytest.mark.slow
def test_a_second_ctrl_c_stops_at_once_and_keeps_the_completed_probes(tmp_path):
    code, stdout, stderr, out = interrupted_session(tmp_path, probes=1, signals=2)
    assert code == 130, stderr
    assert "Traceback" not in stderr, stderr
    assert "stopped" in stdout.splitlines()
    check_interrupted_folder(out, 1)
    assert f"hardprobe simulate --resume {out}" in stdout


def test_a_second_ctrl_c_while_the_outputs_are_written_does_not_abort_them():
    """The handler alone, real SIGINTs to this process: the second raises while probing, but
    only sets a flag once the runner writes the outputs (a test's second Ctrl-C that came after
    a fast probe had ended lost the summary and the map)."""
    from hardprobe.station.interruptions import Interrupt, deferred_interrupt

    probing = Interrupt()
    with pytest.raises(KeyboardInterrupt), deferred_interrupt(probing):
        os.kill(os.getpid(), signal.SIGINT)
        assert probing.requested
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(1.0)  # the handler runs at the next bytecode; this never ends normally
    writing = Interrupt()
    with deferred_interrupt(writing):
        os.kill(os.getpid(), signal.SIGINT)
        writing.writing = True
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.01)
    assert writing.requested and writing.stopped_while_writing
