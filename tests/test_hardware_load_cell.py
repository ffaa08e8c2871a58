"""Load cell backends against the fake transmitter on a pty, and the force watchdog."""

from __future__ import annotations

import time

import numpy as np
import pytest
from fakes.harness import FakeController, time_limit
from fakes.ur5e_kinematics import tcp_pose

from hardprobe.hardware.config import ForceWatchdogConfig, LoadCellHardwareConfig, RobotConfig
from hardprobe.hardware.faults import FaultError
from hardprobe.hardware.force_watchdog import ForceWatchdog
from hardprobe.hardware.load_cell import LoadCell

#: Real-time tests: the fakes and the device threads run on wall-clock deadlines and share the
#: GIL with the session's planning; under heavy CPU load they miss them (3 of 42 failed at load
#: average 6, none at 1-2). A failure is re-run up to twice; three in a row fail the suite.
pytestmark = pytest.mark.flaky(reruns=2)


Q_DOWN = [0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0]
TCP = np.array(RobotConfig().tcp)  # the ball centre the driver sets (models/stylus.sdf)


def _pressing_block(depth: float, stiffness: float) -> dict:
    """A block whose top is ``depth`` (m) above the ball's bottom at Q_DOWN."""
    ball = tcp_pose(np.array(Q_DOWN), TCP)[:3]
    top = ball[2] - 0.0025 + depth
    return {"center": [ball[0], ball[1], top - 0.02], "half": [0.03, 0.03, 0.02],
            "stiffness_n_per_mm": stiffness}  # fmt: skip


@pytest.fixture(params=["ascii", "modbus"])
def pressed(request):
    # 1.5 mm into a 0.4 N/mm block: 0.6 N; raw = -force / 0.001 + 1234 counts
    fake = FakeController(q0=Q_DOWN, block=_pressing_block(0.0015, 0.4), load_cell=request.param)
    yield fake, request.param
    fake.close()


def _config(fake, protocol: str, **kw) -> LoadCellHardwareConfig:
    kw.setdefault("timeout", 0.2)  # the fake shares two busy cores with the rest of the suite
    return LoadCellHardwareConfig(
        port=fake.cell_port, protocol=protocol, sign=-1.0, newtons_per_raw=0.001, **kw
    )


def test_scale_sign_and_tare_give_the_virtual_block_force(pressed):
    fake, protocol = pressed
    cell = LoadCell(_config(fake, protocol, tare_samples=10))
    try:
        with time_limit(10):
            cell.tare_raw = 1234.0  # the fake transmitter's offset, as a free-stylus tare gives
            assert cell.read().force_n == pytest.approx(0.6, rel=1e-3)
            assert cell.tare() == pytest.approx(1234.0 - 600.0, abs=1.0)  # tared in contact
            assert abs(cell.read().force_n) < 2e-3
    finally:
        cell.close()


def test_polling_reaches_its_rate_and_a_silent_cell_is_a_timeout(pressed):
    fake, protocol = pressed
    cell = LoadCell(_config(fake, protocol, tare_samples=5, poll_hz=200.0, min_rate_hz=50.0))
    try:
        with time_limit(15):
            cell.tare()
            cell.start()
            time.sleep(1.3)
            assert cell.rate_hz > 100.0 and cell.fault is None
            fake.fault("cell_silent")
            time.sleep(0.5)
            assert cell.fault is not None and cell.fault.kind == "cell_timeout"
            with pytest.raises(FaultError, match="cell_timeout"):
                cell.latest()
    finally:
        cell.close()


def test_a_rate_below_the_minimum_is_a_fault(pressed):
    fake, protocol = pressed
    cell = LoadCell(_config(fake, protocol, tare_samples=2, poll_hz=40.0, min_rate_hz=30.0))
    cell.config.min_rate_hz = 60.0  # unreachable at 40 Hz polling (bypasses the config check)
    try:
        with time_limit(10):
            cell.tare()
            cell.start()
            time.sleep(1.4)
            assert cell.fault is not None and cell.fault.kind == "cell_rate"
    finally:
        cell.close()


def test_a_missing_port_is_a_clear_error():
    with pytest.raises(ConnectionError, match="cannot open the load cell port"):
        LoadCell(LoadCellHardwareConfig(port="/dev/does-not-exist", protocol="ascii"))


def test_the_watchdog_trips_once_on_over_force(pressed):
    fake, protocol = pressed
    cell = LoadCell(_config(fake, protocol, tare_samples=2))
    trips: list[tuple[str, str]] = []
    try:
        with time_limit(10):
            cell.tare_raw = 1234.0
            cell.start()
            config = ForceWatchdogConfig(limit=0.5)
            dog = ForceWatchdog(config, cell, lambda k, m: trips.append((k, m)))
            t0 = time.monotonic()
            dog.start()
            time.sleep(0.1)
            dog.stop()
    finally:
        cell.close()
    assert [k for k, _ in trips] == ["over_force"] and "0.60 N" in trips[0][1]
    assert dog.trip[2] - t0 < 0.02


def test_the_watchdog_trips_on_a_dead_cell(pressed):
    fake, protocol = pressed
    cell = LoadCell(_config(fake, protocol, tare_samples=2))
    trips: list[str] = []
    try:
        with time_limit(10):
            cell.tare()
            cell.start()
            dog = ForceWatchdog(ForceWatchdogConfig(), cell, lambda k, m: trips.append(k))
            dog.start()
            time.sleep(0.1)
            assert trips == []
            fake.fault("cell_silent")
            time.sleep(0.5)
            dog.stop()
    finally:
        cell.close()
    # the cell's own read timeout or the watchdog's sample-age check, whichever fires first
    assert trips in (["cell_timeout"], ["cell_stale"])


def test_the_fake_cell_frames_carry_the_standard_modbus_crc():
    from fakes.fake_load_cell import crc16_modbus

    assert crc16_modbus(b"123456789") == 0x4B37  # the CRC-16/MODBUS check value
