"""Shared fixtures: small compliant test objects written as SDF files; the skip of the tests that
drive the ur_rtde client where it is not installed; the groups of ``pytest -n`` (make test)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

#: Test modules whose tests connect the unmodified ur_rtde client to the fake controller (or spawn
#: a cell process that does). ur_rtde 1.6.5 has no wheel for Python 3.13 (pyproject.toml leaves it
#: out there), so on 3.13 they are skipped; CI runs them on 3.11.
NEEDS_UR_RTDE = frozenset(
    {
        "test_hardware_cell_process.py",
        "test_hardware_interrupt.py",
        "test_hardware_session.py",
        "test_hardware_station.py",
        "test_hardware_ur_driver.py",
    }
)


#: Test modules that run the fakes on loopback with wall-clock deadlines and SCHED_FIFO
#: processes: under ``pytest -n`` (``make test``) they are one work unit, so two of them never
#: run at once on two workers.
HARDWARE = NEEDS_UR_RTDE | {"test_hardware_fake_ur.py", "test_hardware_load_cell.py"}
#: Under ``pytest -n``, the units that take longest (measured, ``--durations``) start first, so
#: that no long one is left for the end; the others follow in their usual order.
LONGEST_FIRST = (
    "hardware",
    "test_sweep.py",
    "test_resume.py",
    "test_session.py",
    "test_interrupt.py",
    "test_probe_controller.py",
    "test_benchmarks.py",
)


def _unit(nodeid: str) -> str:
    """The ``pytest -n`` work unit of a test: its module's file name, or ``hardware``."""
    name = nodeid.split("::", 1)[0].rsplit("/", 1)[-1]
    return "hardware" if name in HARDWARE else name


def pytest_collection_modifyitems(config, items) -> None:
    if importlib.util.find_spec("rtde_control") is None:
        skip = pytest.mark.skip(reason="ur_rtde is not installed (no wheel for this Python)")
        for item in items:
            if item.path.name in NEEDS_UR_RTDE:
                item.add_marker(skip)
    if hasattr(config, "workerinput"):  # a pytest-xdist worker: the longest units first
        rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
        items.sort(key=lambda item: rank.get(_unit(item.nodeid), len(rank)))


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_make_scheduler(config, log):
    """``pytest -n``: one work unit a test module (its module-scoped fixtures run once), the
    hardware modules one unit, handed out in collection order."""
    from xdist.scheduler import LoadScopeScheduling

    class ModuleScheduling(LoadScopeScheduling):
        def _split_scope(self, nodeid: str) -> str:
            return _unit(nodeid)

    config.option.loadscopereorder = False
    return ModuleScheduling(config, log)


def block_sdf(size: tuple[float, float, float], modulus: float, name: str = "block") -> str:
    """SDF text of a uniform compliant box resting on the table, model frame at its base."""
    sx, sy, sz = size
    return f"""<?xml version="1.0"?>
<sdf version="1.9">
  <model name="{name}">
    <link name="body">
      <visual name="box">
        <pose>0 0 {sz / 2} 0 0 0</pose>
        <geometry><box><size>{sx} {sy} {sz}</size></box></geometry>
      </visual>
      <collision name="box">
        <pose>0 0 {sz / 2} 0 0 0</pose>
        <geometry><box><size>{sx} {sy} {sz}</size></box></geometry>
        <drake:proximity_properties>
          <drake:compliant_hydroelastic/>
          <drake:hydroelastic_modulus>{modulus}</drake:hydroelastic_modulus>
          <drake:hunt_crossley_dissipation>5.0</drake:hunt_crossley_dissipation>
        </drake:proximity_properties>
      </collision>
    </link>
  </model>
</sdf>
"""


@pytest.fixture
def write_block(tmp_path: Path):
    """Returns a function that writes a compliant block SDF and gives its path."""

    def write(size=(0.06, 0.06, 0.04), modulus=200e3, name="block") -> Path:
        path = tmp_path / f"{name}.sdf"
        path.write_text(block_sdf(size, modulus, name))
        return path

    return write


@pytest.fixture(scope="session")
def stalls():
    """A StallMonitor (tests/fakes/harness.py) running for the whole test session: how late
    this machine runs a real-time thread, for the hardware tests' deadlines."""
    from fakes.harness import StallMonitor

    monitor = StallMonitor()
    yield monitor
    monitor.close()
