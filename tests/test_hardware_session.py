"""``hardprobe run``: the unchanged session Diagram on the hardware station, against the fake
UR controller, the fake load cell and a replayed capture of the fake's virtual block (issue 7).

World frame W (docs/design.md §2): the virtual block stands on the table at the centre, 80 x 80 x
40 mm, 0.3 N/mm; the fake places it in the UR base frame B of the scenario's arm (base at
x = -0.4 m, yawed by pi: p_B = (-(x + 0.4), -y, z)). The replayed cloud is the table around the
block plus its top and four sides, in the camera frame C of X_WC = (0.5, 0, 0.45), no rotation.

Protocol: the sessions run the shared probe protocol (the simulated cell's, docs/design.md §4),
not cell.yaml's slower ``protocol:`` section, except one short exploration that runs the template
as shipped. The section holds the speeds not yet verified on the arm, which none of these tests
is about: the halts, the outputs, the hardness and the contact point are the same at either
speed (the fake block is a spring), and at the section's speeds a probe takes 8.1 s of real time
on the fake instead of 4.7 s (the 3-probe explorations here). That the section slows the shared
protocol is tested in test_hardware_config.

Timing: two tiers (tests/fakes/harness.py). By default the TOLERANT timings (2 Hz controller
watchdog, 0.5 s stale timeout and load-cell read timeout, 1 s force-sample age): this VM is
frozen by its host's CPU quota for 100 ms at a time, several times a second when busy (a 1 ms
SCHED_FIFO loop sees the gaps), which trips any deadline under 100 ms whatever the priorities:
that, not the fake's RTDE stream or Meshcat, stopped about one session in ten with a spurious
``stale_data``, ``cell_timeout`` or ``program_not_running``. With ``-m realtime`` the cell.yaml
timings (20 Hz watchdog, 0.05 s timeouts), for a machine with CPUs of its own. A halt is
bounded by its deadline plus the longest stall the StallMonitor saw meanwhile. The station's
device I/O and safety loops run in the cell process (hardware/cell_process.py), so the
session's planning and IK, which hold the GIL for up to ~1.3 s, cannot starve them; it and the
fakes run under SCHED_FIFO. The connect timeout is 1 s a port (the wrong-IP test). A dead link
or a silent peer makes the arm stop at its last servoJ target, and the controller watchdog
stops the program 1/watchdog_min_frequency s after the cell process stops kicking it.
"""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest
import yaml
from fakes import ur5e_kinematics as kin
from fakes.harness import (
    TIERS,
    TOLERANT,
    FakeController,
    cell_yaml,
    hold_gil,
    next_loopback,
    time_limit,
)
from test_session import check_session_folder

import hardprobe.hardware.station as hardware_station
from hardprobe.cli import EXIT_FAULT, main
from hardprobe.cli.exit_codes import EXIT_RUNTIME
from hardprobe.frames import direction_vector

K_BLOCK = 0.3  # N/mm
CENTER_W = np.array([0.0, 0.0, 0.02])
HALF = np.array([0.04, 0.04, 0.02])
X_WC = [0.5, 0.0, 0.45, 0.0, 0.0, 0.0]  # = fakes.harness.X_WC, which cell_yaml sets
TCP = np.array(yaml.safe_load(cell_yaml("127.0.0.1", "/dev/null"))["hardware"]["robot"]["tcp"])
#: The fake's names of the ur_rtde commands that move the arm (servo/stop calls do not).
MOTION_COMMANDS = {"movej", "movej_ik", "movel", "movel_fk", "speedj", "speedl", "servoj"}
SIM_ONLY = ("contact_results", "body_poses", "query_object", "reaction_forces", "sim_station")


def _to_base(p_W: np.ndarray) -> np.ndarray:
    return np.array([-(p_W[0] + 0.4), -p_W[1], p_W[2]])


def _capture_points_W() -> np.ndarray:
    """Table (4 mm grid) around the block and its top and sides (2 mm grid), in W (m)."""
    step, lo, hi = 0.002, CENTER_W - HALF, CENTER_W + HALF
    t = np.arange(-0.15, 0.15 + 1e-9, 0.004)
    tx, ty = (a.ravel() for a in np.meshgrid(t, t))
    off = (np.abs(tx) > HALF[0]) | (np.abs(ty) > HALF[1])
    table = np.column_stack([tx[off], ty[off], np.zeros(off.sum())])
    s = np.arange(lo[0], hi[0] + 1e-9, step)
    sx, sy = (a.ravel() for a in np.meshgrid(s, s))
    top = np.column_stack([sx, sy, np.full(sx.size, hi[2])])
    sz, sw = (a.ravel() for a in np.meshgrid(np.arange(0.0, hi[2] + 1e-9, step), s))
    sides = [np.column_stack([sw, np.full(sw.size, y), sz]) for y in (lo[1], hi[1])] + [
        np.column_stack([np.full(sw.size, x), sw, sz]) for x in (lo[0], hi[0])
    ]
    return np.vstack([table, top, *sides])


def _scenario_yaml(
    host: str,
    cell_port: str,
    capture,
    force_limit: float = 9.0,
    timing: dict | None = None,
    cell_protocol: bool = False,
) -> str:
    """The template cell.yaml for the fake cell, in the TOLERANT tier unless ``timing``; with
    the shared probe protocol unless ``cell_protocol`` (the module docstring says why)."""
    timings = TOLERANT if timing is None else timing
    return cell_yaml(
        host, cell_port, capture=capture, timings=timings, robot__connect_timeout=1.0,
        force_watchdog__limit=force_limit, probe_protocol=None if cell_protocol else {},
    )  # fmt: skip


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    path = tmp_path_factory.mktemp("capture") / "t0.ply"
    points_C = _capture_points_W() - np.array(X_WC[:3])
    o3d.io.write_point_cloud(
        str(path), o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points_C))
    )
    return path


@pytest.fixture(params=TIERS)
def timing(request) -> dict:
    return request.param


@pytest.fixture
def cell(tmp_path, capture, timing):
    """Starts a fake cell; returns a function writing its scenario (optionally a force limit)."""
    block = {"center": _to_base(CENTER_W).tolist(), "half": HALF.tolist(),
             "stiffness_n_per_mm": K_BLOCK}  # fmt: skip
    # The load cell over loopback TCP, not a pty (tests/fakes/fake_load_cell.py says why).
    fake = FakeController(block=block, load_cell="ascii", cell_transport="tcp")

    def scenario(force_limit: float = 9.0, cell_protocol: bool = False):
        path = tmp_path / "cell.yaml"
        text = _scenario_yaml(
            fake.host, fake.cell_port, capture, force_limit, timing, cell_protocol
        )
        path.write_text(text)
        return path

    yield fake, scenario
    fake.close()


@pytest.fixture
def stations(monkeypatch):
    """Records every hardware station the CLI builds, with its cell process."""
    made = []
    real = hardware_station.make_hardware_station

    def spy(scenario):
        station = real(scenario)
        made.append((station, station.cell))
        return station

    monkeypatch.setattr(hardware_station, "make_hardware_station", spy)
    return made


def _argv(scenario, out, *extra: str) -> list[str]:
    """``run`` with ``-q``: stderr holds the warnings and errors only (no session line)."""
    return ["run", "--scenario", str(scenario), "--out", str(out), "--no-progress", "-q", *extra]


def _run(scenario, out, *extra: str) -> int:
    return main(_argv(scenario, out, *extra))


def _one_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, lines
    return lines[0]


def check_block_probes(records: list[dict]) -> None:
    """At least two probes ok, each reading the block's stiffness at the face it pressed: the
    top for ``z-``, a side for a lateral probe."""
    ok = [r for r in records if r["status"] == "ok"]
    assert len(ok) >= 2
    for r in ok:
        assert r["hardness_n_per_mm"] == pytest.approx(K_BLOCK, rel=0.05)
        u = direction_vector(r["direction"])
        axis = int(np.flatnonzero(u)[0])
        face = CENTER_W[axis] - np.sign(u[axis]) * HALF[axis]
        assert r["contact_point"][axis] == pytest.approx(face, abs=5e-4)


def test_a_short_exploration_as_shipped_writes_the_simulated_session_outputs(
    cell, stations, tmp_path, capsys
):
    """The template's own ``protocol:`` section (the cell as shipped), watched in Meshcat.
    The shared protocol's exploration is checked the same way in test_hardware_interrupt."""
    fake, scenario = cell
    out = tmp_path / "session"
    with time_limit(150):
        code = _run(
            scenario(cell_protocol=True), out, "--num1", "2", "--num2", "1", "--yes", "--meshcat"
        )
    assert code == 0, capsys.readouterr().err[-2000:]
    check_block_probes(check_session_folder(out, 3))  # the same checks as a simulated session
    assert {p.name for p in out.iterdir()} >= {
        "probes.jsonl", "probes.csv", "hardness_map.ply", "summary.json", "figure.png",
        "session.yaml",
    }  # fmt: skip
    assert "servoj" in {e["name"] for e in fake.named("command")}
    ((station, cell_process),) = stations
    assert cell_process.fault is None and station.cell is None  # closed cleanly
    assert cell_process.exit_code == 0


def _ball_gap(q) -> float:
    """Height of the ball's bottom above the block top (m), from the fake's joints."""
    X = kin.flange_transform(np.asarray(q)) @ kin.pose_to_matrix(TCP)
    return float(X[2, 3] - 0.0025 - (CENTER_W[2] + HALF[2]))


def _inject_on_approach(
    fake, log, completed: int, kind: str | None, stop: threading.Event, stall: float = 0.0
):
    """Once ``completed`` probes are logged and the ball is approaching the block top (moving,
    1-8 mm above it), holds this process's GIL for ``stall`` s (if > 0), then injects ``kind``
    into the fake; returns a dict with its time (and the longest gap the stall saw)."""
    injected: dict = {}

    def watch():
        while not stop.is_set():
            done = log.exists() and len(log.read_text().splitlines()) >= completed
            state = fake.state()
            moving = np.max(np.abs(state["qd"])) > 1e-5
            if done and moving and 0.001 < _ball_gap(state["q"]) < 0.008:
                if stall > 0.0:
                    injected["stall"] = hold_gil(stall)
                injected["t"] = fake.fault(kind) if kind else time.monotonic()
                return
            time.sleep(0.01)

    thread = threading.Thread(target=watch, daemon=True)
    thread.start()
    return injected, thread


# (fake fault, fault names accepted in the log, probes completed before it, what the halt is
# timed from, the bound (s)). A dead link stops the servoJ targets, so the fake arm stops at
# the last one; a silent peer is seen as stale data after stale_timeout (added to its bound).
# A dropped link can also crash ur_rtde's reconnect thread in the cell process (docs/design.md
# §7): the parent then names it cell_process_died and halts the arm itself.
FAULTS = {
    "link_drop": ("drop_link", {"link_lost", "cell_process_died"}, 1, "injection", 0.1),
    "silent_peer": ("silent", {"stale_data", "link_lost"}, 1, "injection", 0.1),
    "protective_stop": ("protective_stop", {"protective_stop"}, 1, "injection", 0.1),
    "stale_data": ("stale", {"stale_data"}, 1, "detection", 0.1),
    "load_cell_timeout": ("cell_silent", {"cell_timeout", "cell_stale"}, 1, "detection", 0.1),
    "over_force": (None, {"over_force"}, 0, "detection", 0.1),
}


@pytest.mark.parametrize("case", list(FAULTS))
def test_a_fault_mid_probe_halts_the_arm_and_keeps_the_completed_probes(
    case, cell, stations, tmp_path, capsys, stalls
):

    kind, names, completed, reference, bound = FAULTS[case]
    fake, scenario = cell
    # Over-force: the independent watchdog's limit (1 N) below the press's 1.2 N at 4 mm.
    path = scenario(force_limit=1.0) if case == "over_force" else scenario()
    out = tmp_path / "session"
    stop = threading.Event()
    injected, watcher = _inject_on_approach(fake, out / "probes.jsonl", completed, kind, stop)
    argv = _argv(path, out, "--num1", "2", "--num2", "0", "--yes")
    # ur_rtde runs only in the cell process: whatever it does after a lost link cannot end
    # this process, so every case runs the CLI in-process.
    try:
        with time_limit(150):
            code = main(argv)
        err = capsys.readouterr().err
    finally:
        stop.set()
        watcher.join(timeout=5)
    assert code == EXIT_FAULT, err[-2000:]
    line = _one_line(err)
    assert line.startswith("hardprobe: error: stopped by fault:") and "halted" in line
    if completed:
        records = check_session_folder(out, completed + 1)
    else:  # nothing explored yet: no map to check, but the log, table and summary exist
        records = [json.loads(line) for line in (out / "probes.jsonl").read_text().splitlines()]
        assert len(records) == 1
        assert json.loads((out / "summary.json").read_text())["probes"] == 1
        assert (out / "probes.csv").is_file()
    assert [r["status"] for r in records[:completed]] == ["ok"] * completed
    failed = records[-1]
    assert failed["status"] in {f"fault:{n}" for n in names}, failed["status"]
    assert failed["status"] in line
    if kind is not None:
        assert "t" in injected, "the fault was never injected"
    ((_, cell_process),) = stations
    assert cell_process.fault is not None and cell_process.fault.kind in names
    t_ref = injected.get("t") if reference == "injection" else cell_process.fault_time
    halted = fake.halted_after(t_ref - 0.005, 5.0)
    delay = halted["t"] - t_ref
    stall = stalls.worst(t_ref, halted["t"])
    print(
        f"{case}: {failed['status']}, halted {1e3 * delay:.0f} ms after the {reference}"
        f" (longest stall meanwhile {1e3 * stall:.0f} ms)"
    )
    if case == "silent_peer":  # seen as stale data after the stale timeout
        bound += cell_process.config.robot.stale_timeout
    assert delay < bound + stall
    # Left halted: seconds later (outputs written, station closed) the joints are within 1 mrad
    # of where they halted (< 1 mm at the ball; still approaching at 5 mm/s would be > 10 mm).
    np.testing.assert_allclose(fake.state()["q"], halted["q"], atol=1e-3)
    assert fake.state()["unlock_requests"] == 0  # a protective stop is never unlocked


#: How long this process is stalled mid-approach before the controller goes silent (s): past
#: the approach's remaining travel (15 mm past the surface at 5 mm/s, 3 s and more).
STALL_S = 5.0


def test_a_stall_then_a_silent_controller_mid_approach_is_a_fault_not_no_contact(
    cell, stations, tmp_path, capsys
):
    """This process stalls for STALL_S during the second probe's approach (the GIL held, as
    planning holds it), then the controller goes silent. Catching up, Drake's simulator would
    run the stall's seconds of the controller's trajectory on the frozen samples, the approach
    would reach its travel limit before the stale-data fault and the probe would be logged
    ``no_contact`` with exit code 0 (4 of 5 runs before station/pacing.py)."""
    fake, scenario = cell
    out = tmp_path / "session"
    log = out / "probes.jsonl"
    stop = threading.Event()
    injected, watcher = _inject_on_approach(fake, log, 1, "silent", stop, stall=STALL_S)
    try:
        with time_limit(150):
            code = main(_argv(scenario(), out, "--num1", "2", "--num2", "0", "--yes"))
        err = capsys.readouterr().err
    finally:
        stop.set()
        watcher.join(timeout=5)
    assert "t" in injected, "the fault was never injected"
    assert injected["stall"] > STALL_S - 0.1  # nothing else of this process ran meanwhile
    records = [json.loads(line) for line in log.read_text().splitlines()]
    assert [r["status"] for r in records] == ["ok", records[1]["status"]]
    assert records[1]["status"] in {"fault:stale_data", "fault:link_lost"}, records[1]["status"]
    assert code == EXIT_FAULT, err[-2000:]
    ((_, cell_process),) = stations
    assert cell_process.fault is not None and cell_process.fault.kind in {"stale_data", "link_lost"}


def test_a_dry_run_reads_the_cell_and_moves_nothing(cell, tmp_path, capsys):
    fake, scenario = cell
    with time_limit(120):
        code = _run(scenario(), tmp_path / "dry", "--num1", "2", "--num2", "1", "--dry-run",
                    "--dry-run-samples", "3")  # fmt: skip
    assert code == 0
    text = capsys.readouterr().out
    assert "nothing was moved" in text
    phase1 = next(line for line in text.splitlines() if "phase 1:" in line)
    reachable, checked = (int(v) for v in phase1.split(":")[1].split()[0].split("/"))
    assert checked == 3 and reachable >= 1
    sent = {e["name"] for e in fake.named("command")}
    assert {"set_tcp", "set_payload", "set_watchdog"} <= sent  # connected and set up
    assert not sent & MOTION_COMMANDS, sent
    assert fake.named("moving") == []
    assert not (tmp_path / "dry").exists()


@pytest.mark.parametrize("ip", ["192.0.2.1", "closed"])
def test_a_wrong_ip_or_a_closed_port_fails_within_5_s(ip, tmp_path, capture, capsys):
    host = next_loopback() if ip == "closed" else ip  # nothing listens on a fresh loopback
    path = tmp_path / "cell.yaml"
    path.write_text(_scenario_yaml(host, "/dev/null", capture))
    t0 = time.monotonic()
    with time_limit(10):
        code = _run(path, tmp_path / "out", "--yes")
    assert time.monotonic() - t0 < 5.0
    assert code == EXIT_RUNTIME  # a device error: the session could not start
    line = _one_line(capsys.readouterr().err)
    assert f"UR controller {host}" in line


def test_without_yes_and_without_a_terminal_it_refuses_to_move(tmp_path, capture, capsys):
    path = tmp_path / "cell.yaml"
    path.write_text(_scenario_yaml(next_loopback(), "/dev/null", capture))
    assert _run(path, tmp_path / "out") == 2  # pytest's stdin is not a terminal
    assert "confirm with --yes" in _one_line(capsys.readouterr().err)


def test_nothing_in_the_hardware_path_uses_the_sim_only_ports():
    files = sorted(Path(hardware_station.__file__).parent.glob("*.py"))
    assert len(files) >= 8
    hits = [(f.name, name) for f in files for name in SIM_ONLY if name in f.read_text()]
    assert hits == []
