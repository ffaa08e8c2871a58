"""The hardware station Diagram against the fake controller and fake load cell, in real time."""

from __future__ import annotations

import threading
import time

import numpy as np
import open3d as o3d
import pytest
from fakes.harness import TOLERANT, FakeController, cell_config, time_limit
from fakes.ur5e_kinematics import inverse_kinematics, tcp_pose
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from hardprobe.hardware.faults import FaultError
from hardprobe.hardware.station import make_hardware_station
from hardprobe.probing.hardness import fit_slope
from hardprobe.station.pacing import NoCatchUp

Q_DOWN = [0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0]  # tool pointing down
#: The ball centre the driver sets (cell.yaml, models/stylus.sdf).
TCP = np.array(cell_config("127.0.0.1", "/dev/null").robot.tcp)
GAP = 0.002  # ball bottom to block top at Q_DOWN (m)
STATION_PORTS = {
    "ur5e.position_measured",
    "ur5e.velocity_estimated",
    "stylus.force",
    "camera.depth_image",
    "camera.point_cloud",
    "hardware.fault",
}


def _block(stiffness: float) -> dict:
    ball = tcp_pose(np.array(Q_DOWN), TCP)[:3]
    top = ball[2] - 0.0025 - GAP
    return {"center": [ball[0], ball[1], top - 0.02], "half": [0.03, 0.03, 0.02],
            "stiffness_n_per_mm": stiffness}  # fmt: skip


def _q_pressed(depth: float) -> np.ndarray:
    pose = tcp_pose(np.array(Q_DOWN), TCP)
    pose[2] -= GAP + depth
    return inverse_kinematics(pose, TCP, np.array(Q_DOWN))


@pytest.fixture
def cloud_file(tmp_path):
    pcd = o3d.geometry.PointCloud()
    pcd.points = o3d.utility.Vector3dVector(np.array([[0.0, 0.0, 0.5], [0.01, -0.02, 0.45]]))
    path = tmp_path / "capture.ply"
    o3d.io.write_point_cloud(str(path), pcd)
    return path


def _make(stiffness: float, cloud_file, protocol: str = "ascii", extra=None):
    fake = FakeController(q0=Q_DOWN, block=_block(stiffness), load_cell=protocol, extra=extra)
    # The TOLERANT timings (tests/fakes/harness.py): the fakes share two busy cores with the
    # rest of the suite; the fault timing itself is tested in test_hardware_cell_process.py.
    config = cell_config(
        fake.host, fake.cell_port, protocol=protocol, capture=cloud_file, timings=TOLERANT,
        camera__X_WC=[0.5, 0.0, 0.45, 0.0, np.pi / 2, 0.0],
    )  # fmt: skip
    try:
        with time_limit(30):
            station = make_hardware_station(config)
    except BaseException:
        fake.close()
        raise
    return fake, station


def _run(station, q_target: np.ndarray, duration: float, inject=None):
    b = DiagramBuilder()
    st = b.AddSystem(station)
    traj = PiecewisePolynomial.FirstOrderHold(
        [0.0, 0.2, 1.0], np.column_stack([Q_DOWN, Q_DOWN, q_target])
    )
    src = b.AddSystem(TrajectorySource(traj))
    b.Connect(src.get_output_port(), st.GetInputPort("ur5e.position"))
    diagram = b.Build()
    sim = Simulator(diagram)
    sim.set_target_realtime_rate(1.0)
    pace = NoCatchUp(sim)  # as the session runner paces it (station/pacing.py)
    sim.set_monitor(pace)
    sim.Initialize()
    injector = None
    if inject:
        # From another thread, as a signal handler would, once the simulation (not the wall
        # clock) is at 0.5 s: on a busy machine the simulation lags the wall clock by more
        # than the 0.2 s hold, and a halt that lands before the move starts finds an arm that
        # never moved (seen in CI).
        at_half = threading.Event()

        def monitor(ctx) -> EventStatus:
            if ctx.get_time() >= 0.5:
                at_half.set()
            return pace(ctx)

        sim.set_monitor(monitor)
        injector = threading.Thread(target=lambda: at_half.wait() and inject(), daemon=True)
        injector.start()
    with time_limit(int(duration) + 20):
        sim.AdvanceTo(duration)
    if injector:
        injector.join(timeout=5)
    return st, diagram.GetSubsystemContext(st, sim.get_context())


@pytest.fixture
def soft(cloud_file):
    fake, station = _make(0.3, cloud_file)
    yield fake, station
    station.close()
    fake.close()


def test_the_station_has_exactly_the_design_ports(soft):
    _, station = soft
    outputs = {station.get_output_port(i).get_name() for i in range(station.num_output_ports())}
    inputs = {station.get_input_port(i).get_name() for i in range(station.num_input_ports())}
    assert inputs == {"ur5e.position"} and outputs == STATION_PORTS


def test_no_output_depends_on_the_command_input(soft):
    """The device systems' outputs copy state only (state prerequisites), so a controller
    that reads ``ur5e.position_measured`` and writes ``ur5e.position`` forms no loop."""
    _, station = soft
    inputs = range(station.num_input_ports())
    outputs = range(station.num_output_ports())
    assert not any(station.HasDirectFeedthrough(i, o) for i in inputs for o in outputs)


def test_reading_joints_force_and_the_cloud_moves_nothing(soft):
    fake, station = soft
    sim = Simulator(station)  # a dry run: initialize (captures the cloud), evaluate, no steps
    sim.Initialize()
    ctx = sim.get_context()
    np.testing.assert_allclose(
        station.GetOutputPort("ur5e.position_measured").Eval(ctx), Q_DOWN, atol=1e-12
    )
    assert abs(station.GetOutputPort("stylus.force").Eval(ctx)[0]) < 1e-3
    assert station.GetOutputPort("camera.point_cloud").Eval(ctx).size() == 2
    commands = {e["name"] for e in fake.named("command")}
    assert commands == {"set_tcp", "set_payload", "set_watchdog"}  # set-up only, no motion
    assert fake.named("moving") == []


def test_a_short_realtime_simulation_presses_the_virtual_block(soft):
    fake, station = soft
    q_target = _q_pressed(0.002)  # 2 mm into a 0.3 N/mm block: 0.6 N
    st, ctx = _run(station, q_target, 1.5)
    assert st.GetOutputPort("hardware.fault").Eval(ctx) == ""
    np.testing.assert_allclose(st.GetOutputPort("ur5e.position_measured").Eval(ctx), q_target,
                               atol=2e-4)  # fmt: skip
    assert st.GetOutputPort("stylus.force").Eval(ctx)[0] == pytest.approx(0.6, rel=0.05)
    assert "servoj" in [e["name"] for e in fake.named("command")]
    cloud = st.GetOutputPort("camera.point_cloud").Eval(ctx)
    # X_WC = pitch pi/2 about y: p_W = (0.5 + z_C, y_C, 0.45 - x_C)
    np.testing.assert_allclose(cloud.xyzs()[:, 0], [1.0, 0.0, 0.45], atol=1e-12)
    assert st.GetOutputPort("camera.depth_image").Eval(ctx).width() == 0  # replay: no image
    st.check(ctx)


def test_a_protective_stop_mid_motion_is_reported_and_raised(soft):
    fake, station = soft
    st, ctx = _run(station, _q_pressed(0.002), 1.2, inject=lambda: fake.fault("protective_stop"))
    assert "fault:protective_stop" in st.GetOutputPort("hardware.fault").Eval(ctx)
    with pytest.raises(FaultError, match="protective_stop"):
        st.check(ctx)
    assert fake.state()["unlock_requests"] == 0


def test_halt_stops_the_arm_mid_motion_and_latches_user_stop(soft):
    """The second Ctrl-C's ``halt`` at 0.5 s of a 0.2-1.0 s move: the arm stops short of the
    target and does not move again, fault ``user_stop`` is latched and reported, and nothing
    asks the controller to unlock."""
    fake, station = soft
    q_target = _q_pressed(0.002)
    t_halt = []

    def halt():
        t_halt.append(time.monotonic())
        station.halt("Ctrl-C twice: stopped by the operator")

    st, ctx = _run(station, q_target, 1.5, inject=halt)
    assert station.cell.fault is not None and station.cell.fault.kind == "user_stop"
    assert "fault:user_stop" in st.GetOutputPort("hardware.fault").Eval(ctx)
    with pytest.raises(FaultError, match="user_stop"):
        st.check(ctx)
    halted = fake.halted_after(t_halt[0], 2.0)
    assert not [e for e in fake.named("moving") if e["t"] > halted["t"]]
    q_start = np.array(Q_DOWN)
    travelled = np.abs(np.asarray(halted["q"]) - q_start).max()
    assert travelled < 0.9 * np.abs(q_target - q_start).max()
    assert fake.state()["unlock_requests"] == 0


def test_the_force_watchdog_stops_an_overload(cloud_file, stalls):
    fake, station = _make(10.0, cloud_file)  # 10 N/mm: 1 mm in is already over 9 N
    try:
        st, ctx = _run(station, _q_pressed(0.002), 1.5)
        assert station.cell.fault is not None and station.cell.fault.kind == "over_force"
        t_trip = station.cell.fault_time  # the watchdog's trip, latched in the cell process
        halted = fake.halted_after(t_trip - 0.05, 2.0)
        assert halted["t"] - t_trip < 0.1 + stalls.worst(t_trip, halted["t"])
        assert "fault:over_force" in st.GetOutputPort("hardware.fault").Eval(ctx)
        assert halted["force"] < 9.0 + 10.0 * 1.0  # stopped within 1 mm past the limit
    finally:
        station.close()
        fake.close()


def test_a_stepped_press_through_the_station_measures_the_block_hardness(cloud_file):
    """11 samples 0.4 mm apart from contact (docs/design.md §4), read over Modbus from a cell with
    3 mN noise (the sim cell's assumption): the slope is the block's 0.3 N/mm within 5 %."""
    fake, station = _make(0.3, cloud_file, protocol="modbus", extra=["--cell-noise-n", "0.003"])
    try:
        depths = np.arange(11) * 0.4e-3
        hold = 0.12  # s per step: servoJ settles in a few 8 ms periods
        times = 0.2 + hold * np.arange(13)
        qs = [Q_DOWN] + [_q_pressed(d) for d in depths] + [_q_pressed(depths[-1])]  # ZOH end
        b = DiagramBuilder()
        st = b.AddSystem(station)
        traj = PiecewisePolynomial.ZeroOrderHold(times, np.column_stack(qs))
        src = b.AddSystem(TrajectorySource(traj))
        b.Connect(src.get_output_port(), st.GetInputPort("ur5e.position"))
        diagram = b.Build()
        sim = Simulator(diagram)
        sim.set_target_realtime_rate(1.0)
        # Without it Drake catches up after a stall and the holds shrink: the force is read
        # before servoJ has settled (0.265 N/mm once in the suite on 8600d64; a 1 s GIL hold
        # 0.7 s in gave 0.278 and 0.270 without it, 0.301 and 0.299 with it).
        sim.set_monitor(NoCatchUp(sim))
        forces = []
        with time_limit(30):
            sim.Initialize()
            for t in times[2:]:
                sim.AdvanceTo(t - 0.01)  # end of each hold
                ctx = diagram.GetSubsystemContext(st, sim.get_context())
                forces.append(st.GetOutputPort("stylus.force").Eval(ctx)[0])
        fit = fit_slope(depths * 1e3, forces)
        assert fit.slope == pytest.approx(0.3, rel=0.05), forces
        assert fit.r2 > 0.99, forces
        assert st.GetOutputPort("hardware.fault").Eval(ctx) == ""
    finally:
        station.close()
        fake.close()
