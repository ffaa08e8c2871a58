"""UrDriver against the fake controller: guarded connect, set-up, and each injected fault.

The faults that kill the link (``drop_link``, ``silent``) are tested through the cell process
(test_hardware_cell_process.py): afterwards ur_rtde's destructors, which run when a driver
in this process is closed, have segfaulted on the dead link (1 run in 4 of this file), which
ends the whole test run; the cell process never runs them.

Two tiers, as in test_hardware_cell_process.py: TOLERANT timings by default, the cell.yaml
timings with ``-m realtime``; halts are bounded by their deadline plus the longest stall the
StallMonitor saw meanwhile (tests/fakes/harness.py), its normal-priority loop's included: the
driver runs here in the test process at normal priority (the cell process runs it under
SCHED_FIFO), so the other worker's CPU-bound tests can keep its threads waiting with no
real-time loop late (a requested stop halted in 100.8 ms with no real-time stall, 2026-12-25).
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from fakes.harness import (
    TIERS,
    FakeController,
    cell_config,
    next_loopback,
    servo_and_inject,
    time_limit,
)

from hardprobe.hardware.config import RobotConfig
from hardprobe.hardware.faults import FaultError
from hardprobe.hardware.ur_driver import (
    RUNTIME_PLAYING,
    SAFETY_BIT_PROTECTIVE,
    PacketLag,
    UrDriver,
    probe_controller,
)

Q0 = [0.0, -1.9, 1.9, -1.571, -1.571, 0.0]
PERIOD = 0.008


def _robot(host: str, timing: dict, **settings) -> RobotConfig:
    return cell_config(host, "/dev/null", timings=timing, **settings).robot


@pytest.fixture(params=TIERS)
def timing(request) -> dict:
    return request.param


@pytest.fixture
def fake():
    f = FakeController(q0=Q0)
    yield f
    f.close()


@pytest.fixture
def driver(fake, timing):
    d = UrDriver(_robot(fake.host, timing))
    with time_limit(30):
        d.connect()
    yield d
    with time_limit(30):
        d.close()


def test_a_closed_port_fails_fast_with_a_message():
    t0 = time.monotonic()
    with pytest.raises(ConnectionError, match=r"dashboard port 29999.*robot ip"):
        probe_controller(next_loopback(), timeout=2.0)
    assert time.monotonic() - t0 < 5.0


def test_a_malformed_ip_is_a_value_error():
    with pytest.raises(ValueError, match="not an IPv4"):
        probe_controller("192.168.1", timeout=1.0)


def test_a_silent_controller_fails_within_the_timeout(fake):
    fake.fault("silent")
    t0 = time.monotonic()
    with time_limit(10), pytest.raises(ConnectionError, match="did not answer within 1.0 s"):
        UrDriver(_robot(fake.host, {}, robot__connect_timeout=1.0)).connect()
    assert time.monotonic() - t0 < 5.0


def test_connect_sets_tcp_payload_and_the_controller_watchdog(fake, driver):
    state = fake.state()
    np.testing.assert_allclose(state["tcp"], [0.07, 0, 0.08, 0, 0, 0])
    assert state["payload"][0] == pytest.approx(0.08)
    np.testing.assert_allclose(state["payload"][1], [0.048, 0, 0.017])
    assert state["watchdog_hz"] == pytest.approx(driver.config.watchdog_min_frequency)
    np.testing.assert_allclose(driver.sample().q, Q0, atol=1e-12)
    time.sleep(0.3)  # the supervisor keeps the watchdog fed while idle
    assert fake.named("watchdog") == [] and driver.fault is None


def test_servo_j_moves_the_arm_and_limits_the_joint_speed(fake, driver):
    target = np.array(Q0)
    target[0] += 1.0  # far: must be approached at <= pi rad/s
    with time_limit(10):
        for _ in range(25):
            driver.servo_j(target, PERIOD)
            time.sleep(PERIOD)
    q = driver.sample().q
    assert 0.05 < q[0] - Q0[0] <= np.pi * 25 * PERIOD + 0.02
    with pytest.raises(ValueError, match="6 finite"):
        driver.servo_j([0.0] * 5, PERIOD)


def test_a_burst_of_servo_commands_cannot_outrun_the_joint_speed(fake, driver):
    """After a stall Drake's real-time simulator sends the missed commands back to back: each
    step is limited by the wall-clock time since the previous one, so the targets the arm
    chases stay within max_joint_speed of where it could be (sent per period, 60 commands of a
    full pi-rad/s step would put the target 1.5 rad ahead)."""
    with time_limit(10):
        driver.servo_j(np.array(Q0), PERIOD)
        time.sleep(PERIOD)
        q = np.array(Q0)
        t0 = time.monotonic()
        for _ in range(60):
            q[0] += np.pi * PERIOD
            driver.servo_j(q, PERIOD)
        burst = time.monotonic() - t0
        time.sleep(0.3)
        moved = driver.sample().q[0] - Q0[0]
    assert moved <= np.pi * (burst + 2 * PERIOD) + 0.01, (moved, burst)


@pytest.mark.parametrize(
    ("kind", "fault_name"),
    [
        ("stale", "stale_data"),
        ("lagging", "stale_data"),
        ("protective_stop", "protective_stop"),
        ("emergency_stop", "emergency_stop"),
    ],
)
def test_each_fault_halts_the_arm_within_100_ms_and_is_named(
    fake, driver, stalls, kind, fault_name
):
    """Within 100 ms of the injection; stale data within the stale timeout + 50 ms, and data
    that falls behind at 0.5 s a second (its timestamp never stands still for more than one
    4 ms packet) once it is a stale timeout late, twice the timeout after the injection."""
    t0 = time.monotonic()
    delay, error = servo_and_inject(fake, driver, kind, Q0, PERIOD)
    late = {"stale": 1.0, "lagging": 2.0}
    bound = late[kind] * driver.config.stale_timeout + 0.05 if kind in late else 0.1
    assert delay < bound + stalls.worst(t0, time.monotonic(), normal=True)
    assert error is not None, f"the driver did not fault on {kind}"
    assert error.kind == fault_name and fault_name in str(error)
    assert driver.fault is error
    with pytest.raises(FaultError):
        driver.servo_j(Q0, PERIOD)
    assert fake.state()["unlock_requests"] == 0  # never unlocks a protective stop


class _TornReceive:
    """ur_rtde's receive interface whose newest packet becomes a protective stop (safety bit and
    paused program together, as a UR and the fake send it) after ``calls`` getter calls."""

    def __init__(self, calls: int) -> None:
        self.calls = calls

    def _packet(self) -> dict:
        self.calls -= 1
        if self.calls >= 0:
            return {"bits": 0, "runtime": RUNTIME_PLAYING}
        return {"bits": 1 << SAFETY_BIT_PROTECTIVE, "runtime": 3}

    def getTimestamp(self):
        self._packet()
        return 1.0

    def getActualQ(self):
        self._packet()
        return Q0

    getActualQd = getActualQ

    def getSafetyStatusBits(self):
        return self._packet()["bits"]

    def getRuntimeState(self):
        return self._packet()["runtime"]

    def isConnected(self):
        return True


@pytest.mark.parametrize("calls", range(6))
def test_a_protective_stop_arriving_mid_read_is_never_named_program_not_running(calls):
    """Whichever getter the stop's packet lands after, the reading shows no fault yet or the
    protective stop (seen once under load as ``program_not_running``, a torn read)."""
    driver = UrDriver(_robot("127.0.0.1", TIERS[0].values[0]))
    driver._receive = driver._control = _TornReceive(calls)
    try:
        driver._check(driver._read())
    except FaultError as fault:
        assert fault.kind == "protective_stop", fault


def _lags(timestamps: np.ndarray, host: np.ndarray) -> np.ndarray:
    lag = PacketLag()
    out = []
    for ts, now in zip(timestamps, host, strict=True):
        lag.update(now, ts)
        out.append(lag.lag(now))
    return np.array(out)


def test_the_packet_lag_absorbs_jitter_and_drift_and_sees_a_frozen_or_late_stream():
    """250 reads a second for 60 s: 0-3 ms of link jitter and 200 ppm clock drift read under
    3 ms late; a timestamp that freezes (or runs at half speed) at 110 s reads as late as it is
    for the 10 s window, and then stays at the window's lateness (10 s, or 5 s)."""
    rng = np.random.default_rng(0)
    host = 100.0 + np.arange(15000) * 0.004
    jitter = rng.uniform(0.0, 0.003, host.size)
    fresh = 5.0 + (host - 100.0) * (1 + 2e-4) - jitter
    assert PacketLag().lag(100.0) == np.inf
    assert _lags(fresh, host).max() < 0.0031
    since = np.clip(host - 110.0, 0.0, None)
    within = (host >= 110.0) & (host < 120.0)
    for rate in (1.0, 0.5):
        late = _lags(host - 95.0 - rate * since, host)
        np.testing.assert_allclose(late[within], rate * since[within], atol=1e-9)
        np.testing.assert_allclose(late[host >= 120.0], rate * 10.0, atol=0.004)  # one read


def test_a_requested_stop_halts_and_latches(fake, driver, stalls):
    q = np.array(Q0)
    with time_limit(10):
        for _ in range(40):
            q[0] += 0.4 * PERIOD
            driver.servo_j(q, PERIOD)
            time.sleep(PERIOD)
        t0 = time.monotonic()
        driver.stop("over_force", "9.5 N > 9.0 N")
        halted = fake.halted_after(t0 - 0.01, 2.0)
    assert halted["t"] - t0 < 0.1 + stalls.worst(t0, halted["t"], normal=True)
    assert driver.fault.kind == "over_force"
    assert [e["name"] for e in fake.named("command")][-2:] == ["servo_stop", "stopj"]
