"""UrDriver against the fake controller: guarded connect, set-up, and each injected fault."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from fakes.harness import FakeController, next_loopback, time_limit

from hardprobe.hardware.config import RobotConfig
from hardprobe.hardware.faults import FaultError
from hardprobe.hardware.ur_driver import UrDriver, probe_controller

#: Real-time tests: the fakes and the device threads run on wall-clock deadlines and share the
#: GIL with the session's planning; under heavy CPU load they miss them (3 of 42 failed at load
#: average 6, none at 1-2). A failure is re-run up to twice; three in a row fail the suite.
pytestmark = pytest.mark.flaky(reruns=2)

Q0 = [0.0, -1.9, 1.9, -1.571, -1.571, 0.0]
PERIOD = 0.008


@pytest.fixture
def fake():
    f = FakeController(q0=Q0)
    yield f
    f.close()


@pytest.fixture
def driver(fake):
    d = UrDriver(RobotConfig(ip=fake.host))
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
        UrDriver(RobotConfig(ip=fake.host, connect_timeout=1.0)).connect()
    assert time.monotonic() - t0 < 5.0


def test_connect_sets_tcp_payload_and_the_controller_watchdog(fake, driver):
    state = fake.state()
    np.testing.assert_allclose(state["tcp"], [0.07, 0, 0.08, 0, 0, 0])
    assert state["payload"][0] == pytest.approx(0.08)
    np.testing.assert_allclose(state["payload"][1], [0.048, 0, 0.017])
    assert state["watchdog_hz"] == pytest.approx(20.0)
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


def _move_and_inject(fake: FakeController, driver: UrDriver, kind: str) -> tuple[float, dict]:
    """Servos joint 0 at 0.2 rad/s, injects ``kind``, keeps commanding until the driver faults."""
    q = np.array(Q0)
    errors: list[FaultError] = []

    def loop():
        while True:
            q[0] += 0.2 * PERIOD
            try:
                driver.servo_j(q, PERIOD)
            except FaultError as e:
                errors.append(e)
                return
            time.sleep(PERIOD)

    with time_limit(20):
        thread = threading.Thread(target=loop, daemon=True)
        thread.start()
        fake.wait_for("moving", 2.0)
        time.sleep(0.2)
        t_fault = fake.fault(kind)
        halted = fake.wait_for("halted", 3.0, after=t_fault - 0.01)
        thread.join(timeout=5.0)
    assert errors, f"the driver did not fault on {kind}"
    return halted["t"] - t_fault, errors[0]


@pytest.mark.parametrize(
    ("kind", "fault_name"),
    [
        ("drop_link", "link_lost"),
        ("silent", "stale_data"),
        ("stale", "stale_data"),
        ("protective_stop", "protective_stop"),
        ("emergency_stop", "emergency_stop"),
    ],
)
def test_each_fault_halts_the_arm_within_100_ms_and_is_named(fake, driver, kind, fault_name):
    delay, error = _move_and_inject(fake, driver, kind)
    assert delay < 0.1
    assert error.kind == fault_name and fault_name in str(error)
    assert driver.fault is error
    with pytest.raises(FaultError):
        driver.servo_j(Q0, PERIOD)
    if kind not in ("drop_link", "silent"):
        assert fake.state()["unlock_requests"] == 0  # never unlocks a protective stop
    if kind == "silent":
        fake.send(cmd="clear")  # lets ur_rtde's blocked reader finish, so teardown is quick


def test_a_requested_stop_halts_and_latches(fake, driver):
    q = np.array(Q0)
    with time_limit(10):
        for _ in range(40):
            q[0] += 0.4 * PERIOD
            driver.servo_j(q, PERIOD)
            time.sleep(PERIOD)
        t0 = time.monotonic()
        driver.stop("over_force", "9.5 N > 9.0 N")
        halted = fake.wait_for("halted", 2.0, after=t0 - 0.01)
    assert halted["t"] - t0 < 0.1
    assert driver.fault.kind == "over_force"
    assert [e["name"] for e in fake.named("command")][-2:] == ["servo_stop", "stopj"]
