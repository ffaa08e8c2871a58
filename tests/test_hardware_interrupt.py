"""Ctrl-C during ``hardprobe run`` against the fake cell (issue 15): the probe in progress
finishes and retracts, the outputs are written, the arm is left still and its program stopped
cleanly, the exit code is 130, and ``--resume`` finishes the session to its totals.

The SIGINT is a real one, sent to this process by a watcher thread once a probe is logged and
the next is under way (Python runs the handler in the main thread, where the session runs); the
resumed session's probes read the block as a whole exploration must (the shared protocol). The
``soak`` tier runs the issue's 50 short ``run --meshcat`` sessions against the fake cell and
counts the ones a fault stopped.
"""

from __future__ import annotations

import os
import signal
import threading
import time

import numpy as np
import pytest
from fakes.harness import time_limit
from test_hardware_session import (  # noqa: F401 (fixtures)
    _run,
    capture,
    cell,
    check_block_probes,
    stations,
    timing,
)
from test_session import check_session_folder

from hardprobe.cli import main


def _sigint_after(log, probes: int, stop: threading.Event) -> threading.Thread:
    """Sends SIGINT to this process once ``probes`` probes are in ``log``."""

    def watch():
        while not stop.is_set():
            if log.exists() and len(log.read_text().splitlines()) >= probes:
                time.sleep(0.5)  # into the next probe's travel or press
                os.kill(os.getpid(), signal.SIGINT)
                return
            time.sleep(0.02)

    thread = threading.Thread(target=watch, daemon=True)
    thread.start()
    return thread


def test_ctrl_c_on_the_fake_cell_finishes_the_probe_stops_cleanly_and_resumes(
    cell,  # noqa: F811
    stations,  # noqa: F811
    tmp_path,
    capsys,
):
    fake, scenario = cell
    out = tmp_path / "session"
    stop = threading.Event()
    watcher = _sigint_after(out / "probes.jsonl", 1, stop)
    try:
        with time_limit(200):
            code = _run(scenario(), out, "--num1", "2", "--num2", "1", "--yes")
    finally:
        stop.set()
        watcher.join(timeout=5)
    captured = capsys.readouterr()
    assert code == 130, captured.err[-2000:]
    assert "Traceback" not in captured.err
    assert f"hardprobe run --resume {out}" in captured.out
    records = check_session_folder(out, len((out / "probes.jsonl").read_text().splitlines()))
    assert 1 <= len(records) <= 2 and all(r["status"] == "ok" for r in records)
    ((station, cell_process),) = stations
    assert cell_process.fault is None and cell_process.exit_code == 0  # no halt, a clean stop
    assert np.max(np.abs(fake.state()["qd"])) < 1e-3  # the arm is still

    with time_limit(200):
        code = main(["run", "--resume", str(out), "--yes", "--no-progress"])
    captured = capsys.readouterr()
    assert code == 0, captured.err[-2000:]
    assert "for this run only: --no-progress --yes" in captured.err  # logged
    resumed = check_session_folder(out, 3)
    assert resumed[: len(records)] == records
    check_block_probes(resumed)  # the shared protocol's hardness and contact points


@pytest.mark.soak
def test_fifty_short_meshcat_sessions_on_the_fake_cell_stop_none(cell, tmp_path, capsys):  # noqa: F811
    fake, scenario = cell
    codes = []
    for i in range(50):
        with time_limit(300):
            codes.append(
                _run(scenario(), tmp_path / f"s{i}", "--num1", "1", "--num2", "1", "--yes",
                     "--meshcat")
            )  # fmt: skip
        err = capsys.readouterr().err
        if codes[-1] != 0:
            print(f"\nsession {i}: exit {codes[-1]}: {err.strip().splitlines()[-1:]}")
    print(f"\n50 run --meshcat sessions on the fake cell: {codes.count(0)} completed")
    assert codes == [0] * 50
