"""The cell process (hardware/cell_process.py) against the fake controller and load cell.

Each test runs in two tiers (tests/fakes/harness.py): by default with the TOLERANT timings
(deadlines of 0.5 s and more, which hold while the host's CPU quota freezes this VM for 100 ms
at a time), and with ``-m realtime`` with the cell.yaml timings (20 Hz controller watchdog,
0.05 s stale timeout and load-cell read timeout). A halt is bounded by its deadline plus the
longest stall the StallMonitor saw meanwhile. What it must survive: the Drake process holding
the GIL for 1.5 s (the session's planner and IK hold it for up to ~1.3 s); what it must catch:
an overload during such a stall, the parent dying, itself dying.

Length: ~450 lines because the cell process's every safety path (parent and child death, hang,
stall, over-force, pipe) is tested against one spawned process each.
"""

from __future__ import annotations

import multiprocessing as mp
import multiprocessing.connection
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from fakes.harness import (
    TIERS,
    FakeController,
    cell_config,
    cell_yaml,
    hold_gil,
    next_loopback,
    servo_and_inject,
    servo_until_fault,
    time_limit,
)

from hardprobe.hardware.cell_process import CellProcess, _command_loop
from hardprobe.hardware.config import HardwareConfig
from hardprobe.hardware.faults import FaultError
from hardprobe.hardware.shared_state import SharedState
from hardprobe.hardware.ur_driver import RobotSample

Q0 = [0.0, -1.9, 1.9, -1.571, -1.571, 0.0]
#: How long a test waits for an event before calling it missing (s). Under load the event may be
#: late; how late is asserted separately, against the deadline plus the stall measured meanwhile.
EVENT_WAIT = 10.0
PERIOD = 0.008


def _config(host: str, cell_port: str, timing: dict, **robot) -> HardwareConfig:
    robot_settings = {f"robot.{key}": value for key, value in robot.items()}
    return cell_config(host, cell_port, timings={**timing, **robot_settings})


@pytest.fixture(params=TIERS)
def timing(request) -> dict:
    """The timings of the tier this test runs in (tests/fakes/harness.py)."""
    return request.param


@pytest.fixture
def fake():
    f = FakeController(q0=Q0, load_cell="ascii")
    yield f
    f.close()


@pytest.fixture
def cell(fake, timing):
    c = CellProcess(_config(fake.host, fake.cell_port, timing))
    with time_limit(30):
        c.start()
    yield c
    c.close()


def _servo(cell: CellProcess, q: np.ndarray, steps: int, speed: float = 0.2) -> None:
    """Moves joint 0 at ``speed`` rad/s for ``steps`` control periods."""
    for _ in range(steps):
        q[0] += speed * PERIOD
        cell.servo_j(q, PERIOD)
        time.sleep(PERIOD)


def test_the_child_runs_the_devices_under_sched_fifo(fake, cell, stalls):
    if fake.realtime:
        pytest.skip(f"this machine grants no SCHED_FIFO: {fake.realtime}")
    assert cell.scheduling == ""  # the cell process got it too
    assert os.sched_getscheduler(cell.pid) == os.SCHED_FIFO
    before = time.monotonic()  # (this process runs at normal priority: read the clock first)
    sample = cell.sample()
    np.testing.assert_allclose(sample.q, Q0, atol=1e-12)
    # published at 500 Hz, so at most a period (and any stall of the child) old
    assert before - sample.host_time < 0.05 + stalls.worst(before - 0.05, before)
    assert abs(cell.force().force_n) < 1e-3  # tared, stylus free


def test_a_parent_stall_does_not_fault_and_the_watchdog_still_trips_within_it(fake, cell, stalls):
    q = np.array(Q0)
    with time_limit(30):
        _servo(cell, q, 40)
        assert hold_gil(1.5) > 1.4  # the stall really stopped every thread of this process
        assert cell.fault is None, cell.fault
        _servo(cell, q, 25)  # servoing goes on where it was
        before = time.monotonic()
        sample = cell.sample()
        assert before - sample.host_time < 0.05 + stalls.worst(before - 0.05, before)
        assert sample.q[0] == pytest.approx(q[0], abs=0.01)
        # an overload 0.5 s into a second stall: the child's watchdog sees it, alone
        fake.send(cmd="fault", kind="over_force", delay=0.5)
        assert hold_gil(1.5) > 1.4
        injected = fake.wait_for("fault", 5.0, where=lambda e: e["kind"] == "over_force")["t"]
        stopj = fake.wait_for(
            "command", EVENT_WAIT, where=lambda e: e["name"] == "stopj", after=injected
        )
    assert cell.fault is not None and cell.fault.kind == "over_force"
    assert "20." in cell.fault.detail  # the injected 20 N
    trip = cell.fault_time - injected
    stall = stalls.worst(injected, stopj["t"])
    print(
        f"over-force tripped {trip * 1e3:.0f} ms, stopJ sent {1e3 * (stopj['t'] - injected):.0f} ms"
        f" (longest stall meanwhile {stall * 1e3:.0f} ms)"
    )
    assert 0 < trip < 0.1 + stall and stopj["t"] - injected < 0.1 + stall
    assert fake.named("watchdog") == []  # the controller watchdog was kicked all along
    with pytest.raises(FaultError, match="over_force"):
        cell.servo_j(q, PERIOD)


PARENT = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    from hardprobe.hardware.cell_process import CellProcess, _command_loop
    from hardprobe.hardware.config import load_hardware_config

    def main():
        cell = CellProcess(load_hardware_config(sys.argv[1]))
        cell.start()
        print(cell.pid, flush=True)
        q = cell.sample().q.copy()
        while True:
            q[0] += 0.2 * 0.008
            cell.servo_j(q, 0.008)
            time.sleep(0.008)

    if __name__ == "__main__":
        main()
    """
)


def _exited(pid: int) -> bool:
    stat = Path(f"/proc/{pid}/stat")
    return not stat.exists() or stat.read_text().rsplit(")", 1)[1].split()[0] == "Z"


def test_the_parent_dying_stops_the_arm_and_ends_the_child(fake, timing, stalls, tmp_path):
    script = tmp_path / "parent.py"
    script.write_text(PARENT)
    scenario = tmp_path / "cell.yaml"
    scenario.write_text(cell_yaml(fake.host, fake.cell_port, timings=timing))
    parent = subprocess.Popen(
        [sys.executable, str(script), str(scenario)],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        with time_limit(30):
            child = int(parent.stdout.readline())
            fake.wait_for("moving", 5.0)
            time.sleep(0.3)
            t_kill = time.monotonic()
            parent.kill()
            stopj = fake.wait_for(
                "command", EVENT_WAIT, where=lambda e: e["name"] == "stopj", after=t_kill
            )
            halted = fake.halted_after(t_kill, EVENT_WAIT)
            deadline = time.monotonic() + 5.0
            while not _exited(child) and time.monotonic() < deadline:
                time.sleep(0.05)
    finally:
        parent.kill()
        parent.wait(timeout=5)
    # the pipe closes when the kernel has torn the parent down, work done at its normal priority
    stall = stalls.worst(t_kill, halted["t"], normal=True)
    print(
        f"stopJ {1e3 * (stopj['t'] - t_kill):.0f} ms, halted {1e3 * (halted['t'] - t_kill):.0f} ms"
        f" (longest stall meanwhile {stall * 1e3:.0f} ms)"
    )
    assert stopj["t"] - t_kill < 0.1 + stall
    # left alone the arm would coast into its last target for ~150 ms (servoJ's 8 ms lag)
    assert halted["t"] - t_kill < 0.1 + stall
    assert _exited(child)


def test_the_child_dying_is_reported_and_the_parent_halts_the_arm(fake, cell, stalls, monkeypatch):
    """The servo thread gets ``cell_process_died`` and only the monitor thread reaps the child:
    a second ``waitpid`` (``exitcode`` read elsewhere) raced the monitor's, and one ``make
    test`` run's servo thread got BrokenPipeError instead (the monitor stopped the arm 7 ms
    after the kill)."""
    errors: list[FaultError] = []
    reapers: list[str] = []  # the thread of every waitpid on the child
    waitpid = os.waitpid

    def recorded_waitpid(pid: int, options: int):
        if pid == cell.pid:
            reapers.append(threading.current_thread().name)
        return waitpid(pid, options)

    monkeypatch.setattr(os, "waitpid", recorded_waitpid)
    with time_limit(20):
        thread = servo_until_fault(cell, np.array(Q0), errors, PERIOD)
        fake.wait_for("moving", EVENT_WAIT)
        time.sleep(0.2)
        t_kill = time.monotonic()
        os.kill(cell.pid, signal.SIGKILL)  # as a crash inside ur_rtde would: no clean-up
        stop = fake.wait_for(
            "dashboard", EVENT_WAIT, where=lambda e: e["command"] == "stop", after=t_kill
        )
        halted = fake.halted_after(t_kill, EVENT_WAIT)
        thread.join(timeout=5.0)
    ms = {k: round(1e3 * (e["t"] - t_kill)) for k, e in (("stop", stop), ("halted", halted))}
    # this process's monitor thread (normal priority) sees the death and sends the stop
    stall = stalls.worst(t_kill, halted["t"], normal=True)
    print(f"dashboard stop {ms['stop']} ms, halted {ms['halted']} ms after the kill")
    assert stop["t"] - t_kill < 0.1 + stall and halted["t"] - t_kill < 0.1 + stall
    assert cell.fault.kind == "cell_process_died" and "SIGKILL" in cell.fault.detail
    assert errors and errors[0].kind == "cell_process_died"
    with pytest.raises(FaultError, match="cell_process_died"):
        cell.sample()
    assert cell.exit_code == -signal.SIGKILL
    assert reapers and set(reapers) == {"cell-monitor"}, reapers


def test_a_hung_child_is_reported_and_the_parent_halts_the_arm(fake, cell, stalls):
    """SIGSTOP freezes the child (as a deadlock would): it publishes nothing, so the parent's
    next read after HUNG_LIMIT latches ``cell_process_hung`` and sends the dashboard stop."""
    from hardprobe.hardware.cell_process import HUNG_LIMIT

    errors: list[FaultError] = []
    with time_limit(20):
        thread = servo_until_fault(cell, np.array(Q0), errors, PERIOD)
        fake.wait_for("moving", EVENT_WAIT)
        os.kill(cell.pid, signal.SIGSTOP)
        t_stop = time.monotonic()
        try:
            while time.monotonic() - t_stop < HUNG_LIMIT + 1.0:
                try:
                    cell.sample()
                except FaultError:
                    break
                time.sleep(0.01)
            stop = fake.wait_for("dashboard", EVENT_WAIT, where=lambda e: e["command"] == "stop")
            halted = fake.halted_after(t_stop, EVENT_WAIT)
        finally:
            os.kill(cell.pid, signal.SIGCONT)
        thread.join(timeout=5.0)
    assert cell.fault.kind == "cell_process_hung"
    # The age counts from the child's last sample, up to one publish period before the SIGSTOP.
    stall = stalls.worst(t_stop, halted["t"])
    assert HUNG_LIMIT - 0.01 <= stop["t"] - t_stop < HUNG_LIMIT + 0.2 + stall
    assert halted["t"] - t_stop < HUNG_LIMIT + 0.2 + stall
    assert errors and errors[0].kind == "cell_process_hung"


def test_a_child_that_stops_reading_cannot_block_the_parent(fake, cell):
    """A stopped child reads no command: once its pipe is full, servo_j raises
    ``cell_process_hung`` within HUNG_LIMIT instead of blocking the Drake loop, and close
    returns (it kills the child) instead of blocking on the close request."""
    from hardprobe.hardware.cell_process import CLOSE_TIMEOUT, HUNG_LIMIT

    q = np.array(Q0)
    raised, blocked = None, 0.0
    with time_limit(60):
        os.kill(cell.pid, signal.SIGSTOP)
        deadline = time.monotonic() + 30.0
        while raised is None and time.monotonic() < deadline:
            t = time.monotonic()
            try:
                cell.servo_j(q, PERIOD)  # back to back: fills the pipe in well under a second
            except FaultError as e:
                raised = e
            blocked = max(blocked, time.monotonic() - t)
        t0 = time.monotonic()
        cell.close()
        closing = time.monotonic() - t0
    assert raised is not None and raised.kind == "cell_process_hung", raised
    assert "pipe is full" in raised.detail
    assert blocked < HUNG_LIMIT + 1.0  # the call that found the pipe full waited HUNG_LIMIT
    assert closing < CLOSE_TIMEOUT + 2.0 and cell.exit_code == -signal.SIGKILL


@pytest.mark.parametrize(("kind", "name"), [("drop_link", "link_lost"), ("silent", "stale_data")])
def test_a_dead_link_halts_the_arm_within_100_ms_and_is_named(fake, cell, stalls, kind, name):
    """A dropped link halts within 100 ms (the arm stops at the last servoJ target, and the
    controller's RTDE input watchdog, the stop of last resort, stops the program within its
    period: nothing the host sends can arrive); a silent one within the stale timeout + 50 ms."""
    t0 = time.monotonic()
    delay, error = servo_and_inject(fake, cell, kind, Q0, PERIOD)
    stall = stalls.worst(t0, time.monotonic())
    print(f"{kind}: {cell.fault.kind}, halted {1e3 * delay:.0f} ms after it")
    bound = 0.1 if kind == "drop_link" else cell.config.robot.stale_timeout + 0.05
    assert delay < bound + stall
    assert error is not None and cell.fault.kind == error.kind
    if kind == "drop_link":
        (injected,) = fake.named("fault")
        period = 1.0 / cell.config.robot.watchdog_min_frequency
        stopped = fake.wait_for("program_stopped", period + 1.0, after=injected["t"])
        assert stopped["reason"] == "RTDE input watchdog", stopped
        assert stopped["t"] - injected["t"] < period + 0.05 + stalls.worst(t0, time.monotonic())
    if kind == "drop_link" and error.kind == "cell_process_died":
        # ur_rtde's own reconnect thread raced a call on the dropped link and crashed the child
        # (docs/design.md §7): contained, the parent named it and halted the arm (asserted above).
        assert "killed by SIGSEGV" in error.detail or "killed by SIGABRT" in error.detail, error
        assert cell.exit_code < 0
        return
    assert error.kind == name
    if kind == "silent":
        fake.send(cmd="clear")
    cell.close()
    assert cell.exit_code == 0  # ended by itself, ur_rtde's destructors skipped


def test_a_requested_stop_halts_and_latches(fake, cell, stalls):
    q = np.array(Q0)
    with time_limit(10):
        _servo(cell, q, 40, speed=0.4)
        t0 = time.monotonic()
        cell.stop("user_stop", "stopped by the operator")
        halted = fake.halted_after(t0 - 0.01, EVENT_WAIT)
        while cell.fault is None and time.monotonic() - t0 < 1.0:
            time.sleep(0.005)
    assert halted["t"] - t0 < 0.1 + stalls.worst(t0, halted["t"])
    assert cell.fault.kind == "user_stop" and cell.fault_time >= t0
    assert [e["name"] for e in fake.named("command")][-2:] == ["servo_stop", "stopj"]


def test_a_clean_close_stops_the_script_and_the_exit_closes_every_connection(fake, cell):
    """The child stops servoing and the control script, then exits without ur_rtde's
    destructors: the kernel closes its sockets, so the controller sees every connection end."""
    with time_limit(10):
        _servo(cell, np.array(Q0), 20)
        t0 = time.monotonic()
        cell.close()
        stopped = fake.wait_for("program_stopped", EVENT_WAIT, after=t0)
        opened = sorted(e["port"] for e in fake.named("connected"))
        deadline = time.monotonic() + EVENT_WAIT
        while (closed := sorted(e["port"] for e in fake.named("disconnected"))) != opened:
            assert time.monotonic() < deadline, f"still open: {opened} against {closed} closed"
            time.sleep(0.05)
    assert [e["name"] for e in fake.named("command")][-1] == "stop_script"
    assert stopped["reason"] == "stop script command"
    assert cell.exit_code == 0 and 30004 in opened


def _silent(fake):
    fake.fault("silent")
    return fake.host, fake.cell_port, {"connect_timeout": 1.0}


def _silent_cell(fake):
    fake.fault("cell_silent")
    return fake.host, fake.cell_port, {}


STARTUP_ERRORS = {
    "closed port": (lambda f: (next_loopback(), "/dev/null", {}), ConnectionError,
                    r"dashboard port 29999.*robot ip"),
    "silent peer": (_silent, ConnectionError, "did not answer within 1.0 s"),
    "missing serial port": (lambda f: (f.host, "/dev/does-not-exist", {}), ConnectionError,
                            "cannot open the load cell port"),
    "tare failure": (_silent_cell, FaultError, "cell_timeout"),
}  # fmt: skip


@pytest.mark.parametrize("case", list(STARTUP_ERRORS))
def test_start_up_errors_come_back_as_they_are_raised_in_the_child(fake, timing, case):
    setup, error, message = STARTUP_ERRORS[case]
    host, port, robot = setup(fake)
    cell = CellProcess(_config(host, port, timing, **robot))
    spawn = _spawn_time()  # what starting the child costs on this machine now
    t0 = time.monotonic()
    with time_limit(20 + int(2 * spawn)), pytest.raises(error, match=message):
        cell.start()
    assert time.monotonic() - t0 < 5.0 + 2 * spawn, spawn
    assert cell.exit_code == 0  # the child ended by itself after reporting
    if case == "silent peer":
        fake.send(cmd="clear")


def _spawn_time() -> float:
    """Seconds to start a Python that imports what the cell process imports (this machine's
    speed now: ~1 s idle, 5-10 s at load 20)."""
    t0 = time.monotonic()
    subprocess.run([sys.executable, "-c", "import numpy, rtde_control, rtde_receive, serial"],
                   check=True)  # fmt: skip
    return time.monotonic() - t0


def _write_records(shared: SharedState, count: int) -> None:
    """Child: writes robot records whose 16 values all equal the record number."""
    from hardprobe.hardware.ur_driver import RobotSample

    for k in range(1, count + 1):
        v = float(k)
        shared.write_sample(RobotSample(v, v, np.full(6, v), np.full(6, v), k, k))


def test_the_seqlock_never_hands_out_a_torn_record():
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    shared = SharedState.allocate(ctx)
    assert shared.read_sample() is None and shared.read_fault() is None  # nothing written yet
    writer = ctx.Process(target=_write_records, args=(shared, 300_000))
    writer.start()
    seen, torn = 0, 0
    with time_limit(60):
        while writer.is_alive() or seen == 0:
            s = shared.read_sample()
            if s is None:
                continue
            values = [s.host_time, s.timestamp, *s.q, *s.qd, s.safety_status_bits]
            torn += len(set(values)) != 1
            seen += 1
        writer.join()
    assert seen > 1000 and torn == 0
    assert shared.read_sample().host_time == 300_000.0
    shared.write_fault(FaultError("over_force", "|9.50 N| exceeds the 9.00 N limit"), 12.5)
    fault, t = shared.read_fault()
    assert (fault.kind, fault.detail, t) == (
        "over_force",
        "|9.50 N| exceeds the 9.00 N limit",
        12.5,
    )


class _RecordingDriver:
    """Stands in for UrDriver in the child's command loop: records the targets it is sent."""

    def __init__(self) -> None:
        self.targets: list[np.ndarray] = []
        self.stops: list[str] = []

    def sample(self) -> RobotSample:
        return RobotSample(time.monotonic(), 0.0, np.array(Q0), np.zeros(6), 0, 2)

    def servo_j(self, q, period: float) -> None:
        self.targets.append(np.array(q))

    def stop(self, kind: str, message: str) -> None:
        self.stops.append(kind)


class _NoCell:
    def peek(self):
        return None


def test_a_burst_of_servo_commands_is_sent_as_its_newest_target():
    """Drake's real-time catch-up after a stall sends many servo targets at once: the child's
    loop sends the newest of those waiting, once, and still runs a stop among them."""
    ctx = mp.get_context("spawn")
    parent, child = ctx.Pipe()
    for k in range(200):  # ~30 kB: within the pipe's buffer, so no reader is needed yet
        parent.send(("servo", [float(k)] + Q0[1:], PERIOD))
    parent.send(("stop", "user", "stopped by the test"))
    closer = threading.Timer(0.2, parent.send, args=(("close",),))
    closer.start()
    driver = _RecordingDriver()
    with time_limit(10):
        _command_loop(
            child, SharedState.allocate(ctx), driver, _NoCell(), os.getppid(), threading.Event()
        )
    closer.join()
    assert driver.stops == ["user"]
    assert [q[0] for q in driver.targets] == [199.0]
