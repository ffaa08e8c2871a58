"""The fake UR controller against the unmodified ur_rtde 1.6.5 client (loopback only).

These prove the fake speaks the real protocols: ur_rtde's own RTDEReceiveInterface and
RTDEControlInterface connect, negotiate, upload their control script, read joints and command
motion, and the kinematic arm moves at the commanded speeds.
"""

from __future__ import annotations

import os
import time

import numpy as np
import pytest
from fakes.harness import FakeController, time_limit

from hardprobe.hardware.ur_driver import probe_controller

# ur_rtde has no wheel for Python 3.13, where pyproject.toml leaves it out.
rtde_control = pytest.importorskip("rtde_control", reason="ur_rtde is not installed")
rtde_receive = pytest.importorskip("rtde_receive", reason="ur_rtde is not installed")

Q0 = [0.0, -1.9, 1.9, -1.571, -1.571, 0.0]


def _wait_until(condition, timeout: float = 5.0) -> None:
    """Waits (bounded) for a receive interface's cached state, which lags a few packets, and
    on a busy machine its reader thread more (0.3 s was too short with the suite's two workers
    and two busy loops on 2 cores); returns as soon as ``condition`` holds."""
    deadline = time.monotonic() + timeout
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.005)


def _assert_reaches(read, target, atol: float) -> None:
    """Waits (bounded) until ``read()`` is within ``atol`` of ``target`` in every element, then
    asserts it. The wait and the assertion share one tolerance: with ``np.allclose``'s default
    rtol (1e-5) the wait accepted the packet one 2 ms tick before a moveL's end (1.5e-6 m short)
    and the stricter assertion then failed on it (a lagging reader under load, 1 run in 3)."""
    _wait_until(lambda: np.allclose(read(), target, rtol=0.0, atol=atol))
    np.testing.assert_allclose(read(), target, rtol=0.0, atol=atol)


def _motion_time(fake, after: float) -> float:
    """How long (s) the fake's arm moved, first motion after ``after`` (time.monotonic) to its
    halt, in the controller's own time (its cycles run, 2 ms each): the profile ur_rtde asked for,
    not how late a busy machine ran the fake's loop (a 0.45 s moveL once spanned 0.58 s of
    wall time with no stall seen by the StallMonitor) or the client's round trip."""
    start = fake.wait_for("moving", 5.0, after=after)
    end = fake.wait_for("halted", 5.0, after=start["t"])
    return end["controller_t"] - start["controller_t"]


@pytest.fixture
def fake():
    f = FakeController(q0=Q0)
    yield f
    f.close()


@pytest.fixture
def clients(fake):
    opened = []
    with time_limit(30):
        r = rtde_receive.RTDEReceiveInterface(fake.host, 500.0)
        opened.append(r)
        c = rtde_control.RTDEControlInterface(fake.host, 500.0)
        opened.append(c)
    yield r, c
    opened.clear()  # ur_rtde's destructors disconnect


def test_receive_interface_reads_the_fake_joints_and_a_running_clock(fake, stalls):
    with time_limit(20):
        r = rtde_receive.RTDEReceiveInterface(fake.host, 500.0)
        try:
            assert r.isConnected()
            np.testing.assert_allclose(r.getActualQ(), Q0, atol=1e-12)
            t0, w0 = r.getTimestamp(), time.monotonic()
            time.sleep(0.1)
            ticked, slept = r.getTimestamp() - t0, time.monotonic() - w0
            late = stalls.worst(w0 - 0.05, w0 + slept, normal=True)  # the cached reads lag
            assert slept - 0.05 - late < ticked < slept + 0.05 + late
            assert r.getRuntimeState() == 1  # stopped: no program yet
            assert not r.isProtectiveStopped()
        finally:
            del r  # the destructor disconnects
    outputs = fake.named("rtde_outputs")[0]["names"]
    assert "actual_q" in outputs and "safety_status_bits" in outputs  # ur_rtde's default recipe


def _threads(pid: int) -> int:
    return len(os.listdir(f"/proc/{pid}/task"))


def test_the_fake_keeps_no_thread_of_a_closed_connection(fake):
    """Each RTDE connection's 500 Hz stream ends with it, also one that never started streaming
    (the driver's port check, once a session): one left behind per session made a long-lived
    fake spin ~40 threads (85 % of a core, under SCHED_FIFO) after 40 sessions."""
    with time_limit(60):
        before = _threads(fake.proc.pid)
        for _ in range(3):
            probe_controller(fake.host, timeout=5.0)
            r = rtde_receive.RTDEReceiveInterface(fake.host, 500.0)
            r.disconnect()
            del r
        deadline = time.monotonic() + 5.0
        while _threads(fake.proc.pid) > before and time.monotonic() < deadline:
            time.sleep(0.05)
    assert _threads(fake.proc.pid) <= before


def test_an_unknown_output_name_is_answered_not_found_as_ur_rtde_expects(fake):
    with time_limit(20), pytest.raises(RuntimeError, match=r"not found by the controller.*no_such"):
        rtde_receive.RTDEReceiveInterface(fake.host, 500.0, ["timestamp", "no_such_field"])


def test_control_interface_uploads_its_script_and_moves_at_the_commanded_speed(
    fake, clients, stalls
):
    r, c = clients
    started = fake.named("program_started")
    assert started and started[0]["name"] == "rtde_control" and started[0]["reg_offset"] == 0
    _wait_until(c.isProgramRunning)
    assert c.isProgramRunning()
    target = list(Q0)
    target[0] += 0.2
    t0 = time.monotonic()
    with time_limit(10):
        assert c.moveJ(target, 0.5, 1.0)
    _assert_reaches(r.getActualQ, target, atol=1e-9)
    # 0.2 rad with a = 1 rad/s^2 never reaches 0.5 rad/s: triangle, t = 2 sqrt(d / a)
    assert 0.9 * 2 * np.sqrt(0.2) < _motion_time(fake, t0) < 1.1 * 2 * np.sqrt(0.2)


def test_tcp_payload_and_a_straight_movel(fake, clients, stalls):
    r, c = clients
    with time_limit(20):
        assert c.setTcp([0.0, 0.0, 0.075, 0.0, 0.0, 0.0])
        assert c.setPayload(0.09, [0.0, 0.0, 0.02])
        state = fake.state()
        np.testing.assert_allclose(state["tcp"], [0, 0, 0.075, 0, 0, 0])
        assert state["payload"][0] == pytest.approx(0.09)
        np.testing.assert_allclose(c.getTCPOffset(), [0, 0, 0.075, 0, 0, 0])
        pose = np.array(r.getActualTCPPose())
        target = pose.copy()
        target[2] -= 0.02
        t0 = time.monotonic()
        assert c.moveL(list(target), 0.05, 1.0)
    _assert_reaches(r.getActualTCPPose, target, atol=1e-6)
    # 20 mm at 50 mm/s with 1 m/s^2 ramps: 0.4 s + 0.05 s
    assert 0.85 * 0.45 < _motion_time(fake, t0) < 1.15 * 0.45


def test_servoj_follows_a_streamed_target_and_servostop_halts(fake, clients):
    r, c = clients
    q = np.array(Q0)
    with time_limit(20):
        for k in range(100):
            t = c.initPeriod()
            q[0] = Q0[0] + 0.002 * k
            c.servoJ(list(q), 0.0, 0.0, 0.008, 0.1, 300)
            c.waitPeriod(t)
        time.sleep(0.05)
        assert r.getActualQ()[0] == pytest.approx(q[0], abs=1e-4)
        assert c.servoStop(5.0)
    halted = fake.wait_for("halted", 2.0)
    assert halted["q"][0] == pytest.approx(q[0], abs=2e-3)


def test_async_movel_is_halted_by_the_rtde_watchdog_when_the_host_stops_writing(
    fake, clients, stalls
):
    r, c = clients
    with time_limit(20):
        assert c.setWatchdog(20.0)
        c.kickWatchdog()
        pose = np.array(r.getActualTCPPose())
        target = pose.copy()
        target[2] -= 0.1
        assert c.moveL(list(target), 0.01, 1.0, True)
        t_last_write = time.monotonic()
        fake.wait_for("moving", 2.0)
        watchdog = fake.wait_for("watchdog", 2.0)
        halted = fake.halted_after(watchdog["t"] - 0.01, 2.0)
    # 1 / 20 Hz, plus the fake's cycle; this process may read the clock late after its write
    gap = watchdog["t"] - t_last_write
    late = stalls.worst(t_last_write - 0.1, halted["t"], normal=True)
    assert 0.045 - late < gap < 0.08 + late
    assert halted["t"] - watchdog["t"] < 0.02 + stalls.worst(watchdog["t"], halted["t"])
    _wait_until(lambda: not c.isProgramRunning())
    assert not c.isProgramRunning()
    assert abs(r.getActualTCPPose()[2] - pose[2]) < 0.002 + 0.01 * late  # 10 mm/s, ~50 ms
