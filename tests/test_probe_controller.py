"""The probe controller in the simulated cell: five directions on a block, and the endings."""

from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from hardprobe.frames import BALL_RADIUS, direction_vector
from hardprobe.probing.protocol import ProbeProtocol
from hardprobe.probing.records import ProbeTarget
from hardprobe.station.ideal_probe import IdealProbe
from hardprobe.station.scenario import load_scenario
from hardprobe.station.session import probe_controller_config
from hardprobe.station.sim_station import make_sim_station
from hardprobe.systems.probe_controller import (
    ControllerStatus,
    ProbeController,
    ProbeControllerConfig,
)

#: An 8 cm cube standing at x = 0.07 m (its x+ face at x = 0.03 m, where the x+ direction
#: is reachable with the default base pose); side targets 5.5 cm up.
CENTER = np.array([0.07, 0.0, 0.0])
SIZE = 0.08
LO = CENTER + np.array([-SIZE / 2, -SIZE / 2, 0.0])
HI = CENTER + np.array([SIZE / 2, SIZE / 2, SIZE])
SIDE_Z = 0.055
#: Controller and command period (s), set in the scenario so the station's command
#: interpolator differentiates at the rate commands arrive (a mismatch, 2 ms commands into a
#: 1 ms interpolator, read 6-7 % high, measured). At the plant's 1 ms step the hardness is
#: ~4 % above the ideal probe (the default 2 ms: 4.2-4.8 %, measured by the controller's author).
PERIOD = 0.001
FACE_TARGETS = {
    "z-": (CENTER[0], 0.0, HI[2]),
    "x+": (LO[0], 0.0, SIDE_Z),
    "x-": (HI[0], 0.0, SIDE_Z),
    "y+": (CENTER[0], LO[1], SIDE_Z),
    "y-": (CENTER[0], HI[1], SIDE_Z),
}


def write_block(path: Path, modulus: float) -> Path:
    """A frictionless compliant cube: friction of the compliant flanks on the ball, which is
    more than half buried at 4 mm, adds up to ~10 % to the held force in the sim and is not
    part of the quasi-static ideal probe."""
    half = SIZE / 2
    path.write_text(
        f"""<?xml version="1.0"?>
<sdf version="1.9"><model name="block"><link name="block">
<collision name="body"><pose>0 0 {half} 0 0 0</pose>
<geometry><box><size>{SIZE} {SIZE} {SIZE}</size></box></geometry>
<drake:proximity_properties><drake:compliant_hydroelastic/>
<drake:hydroelastic_modulus>{modulus}</drake:hydroelastic_modulus>
<drake:mesh_resolution_hint>0.01</drake:mesh_resolution_hint>
<drake:hunt_crossley_dissipation>5.0</drake:hunt_crossley_dissipation>
<drake:mu_dynamic>0.0</drake:mu_dynamic><drake:mu_static>0.0</drake:mu_static>
</drake:proximity_properties></collision>
<visual name="body"><pose>0 0 {half} 0 0 0</pose>
<geometry><box><size>{SIZE} {SIZE} {SIZE}</size></box></geometry></visual>
</link></model></sdf>"""
    )
    return path


def make_scenario(sdf: Path):
    x, y, z = CENTER
    return load_scenario(
        data=f"object: {{name: {sdf}, pose: {{translation: [{x}, {y}, {z}]}}}}\n"
        f"arm: {{command_period: {PERIOD}}}"
    )


class Cell:
    """Station + controller, with the station's force logged; targets fixed on the port."""

    def __init__(self, scenario, protocol: ProbeProtocol | None = None) -> None:
        builder = DiagramBuilder()
        self.station = builder.AddSystem(make_sim_station(scenario))
        self.controller = builder.AddSystem(
            ProbeController(probe_controller_config(scenario), protocol, obstacle_aabb=(LO, HI))
        )
        for name in ("ur5e.position_measured", "stylus.force"):
            builder.Connect(self.station.GetOutputPort(name), self.controller.GetInputPort(name))
        builder.Connect(
            self.controller.GetOutputPort("ur5e.position"),
            self.station.GetInputPort("ur5e.position"),
        )
        self.force_log = LogVectorOutput(self.station.GetOutputPort("stylus.force"), builder)
        self.command_log = LogVectorOutput(
            self.controller.GetOutputPort("ur5e.position"), builder, publish_period=PERIOD
        )
        self.diagram = builder.Build()
        self.simulator = Simulator(self.diagram)
        self.context = self.simulator.get_mutable_context()
        self.controller_context = self.controller.GetMyMutableContextFromRoot(self.context)
        self.simulator.Initialize()

    def probe(self, target: ProbeTarget, max_time: float = 40.0):
        self.controller.GetInputPort("target").FixValue(self.controller_context, target)
        start = self.context.get_time()
        result = None
        while self.context.get_time() - start < max_time:
            self.simulator.AdvanceTo(self.context.get_time() + 0.25)
            result = self.controller.GetOutputPort("probe_result").Eval(self.controller_context)
            if result is not None and result.index == target.index:
                return result
        raise AssertionError(f"probe {target} did not end within {max_time} s")

    def ball_outside_block(self) -> bool:
        q = self.station.GetOutputPort("ur5e.position_measured").Eval(
            self.station.GetMyContextFromRoot(self.context)
        )
        p = self.controller.ik.ball_center(q)
        gap = np.maximum(LO - p, p - HI).max()
        return bool(gap > BALL_RADIUS)

    def forces_between(self, t0: float, t1: float) -> np.ndarray:
        log = self.force_log.FindLog(self.context)
        times = log.sample_times()
        return log.data()[0][(times >= t0) & (times <= t1)]


@pytest.fixture(scope="module")
def five_probes(tmp_path_factory):
    sdf = write_block(tmp_path_factory.mktemp("block") / "block.sdf", 3.0e6)
    scenario = make_scenario(sdf)
    cell = Cell(scenario)
    ideal = IdealProbe(scenario)
    out = {"cell": cell}
    for index, (name, point) in enumerate(FACE_TARGETS.items()):
        result = cell.probe(ProbeTarget(index, 2, point, name))
        out[name] = (result, ideal.probe(point, name), cell.ball_outside_block())
    return out


@pytest.mark.parametrize("name", list(FACE_TARGETS))
def test_probe_on_each_face_matches_the_ideal_probe(five_probes, name):
    result, ideal, outside = five_probes[name]
    assert result.status == "ok", result.extra
    assert result.displacement_mm.size == 11
    assert result.force_n.size == 11
    assert ideal.status == "ok"
    assert result.hardness_n_per_mm == pytest.approx(ideal.hardness_n_per_mm, rel=0.05)
    u = direction_vector(name)
    surface = np.asarray(FACE_TARGETS[name])
    # Distance of the contact point from the true face plane, along the probe direction.
    assert abs((result.contact_point - surface) @ u) < 0.5e-3
    assert np.linalg.norm(result.contact_point - surface) < 1e-3
    # Press steps are 0.4 mm from the contact; the contact sample is where the stop ended.
    d = result.displacement_mm
    assert 0.0 <= d[0] < 0.1
    assert np.all(np.abs(d[1:] - 0.4 * np.arange(1, 11)) < 0.02)
    assert result.fit_r2 > 0.9
    for key in ("time_travel_s", "time_approach_s", "time_press_s", "time_retract_s"):
        assert result.extra[key] > 0
    for key in ("fit_intercept_n", "fit_residual_rms_n", "fit_quadratic_c", "fit_hertz_c"):
        assert np.isfinite(result.extra[key])
    assert outside


def test_commands_respect_the_joint_velocity_limit(five_probes):
    cell = five_probes["cell"]
    commands = cell.command_log.FindLog(cell.context).data()
    steps = np.abs(np.diff(commands, axis=1))
    assert steps.shape[1] > 10_000
    assert steps.max() <= np.pi * PERIOD + 1e-12


@pytest.fixture(scope="module")
def hard_cell(tmp_path_factory):
    # 20 MPa over H = 4 cm passes 8 N about 1.6 mm deep: within the 4 mm press.
    sdf = write_block(tmp_path_factory.mktemp("hard") / "hard.sdf", 2.0e7)
    return Cell(make_scenario(sdf))


def test_overload_stops_and_retracts(hard_cell):
    result = hard_cell.probe(ProbeTarget(0, 1, FACE_TARGETS["z-"], "z-"))
    assert result.status == "overload"
    assert 3 <= result.displacement_mm.size < 11
    assert np.isfinite(result.hardness_n_per_mm)
    tared = hard_cell.forces_between(result.t_start, result.t_end) - result.extra["tare_n"]
    assert tared.max() > 8.0
    assert tared.max() <= 8.8
    assert hard_cell.ball_outside_block()


def test_empty_space_is_no_contact(hard_cell):
    point = (CENTER[0], 0.0, HI[2] + 0.05)
    result = hard_cell.probe(ProbeTarget(1, 1, point, "z-"))
    assert result.status == "no_contact"
    assert result.contact_point is None
    assert result.displacement_mm.size == 0
    assert hard_cell.ball_outside_block()


def test_a_probe_line_into_the_table_is_shortened_not_refused(hard_cell):
    """A z- target 12 mm above bare table: the full line (travel limit + press, 31.5 mm) would
    take the ball into the table, so the approach stops where the arm's clearance ends, past
    the target (the ball's surface reaches it), and the probe is ``no_contact``."""
    point = (-0.01, 0.0, 0.012)
    result = hard_cell.probe(ProbeTarget(3, 1, point, "z-"))
    assert result.status == "no_contact"
    log = hard_cell.command_log.FindLog(hard_cell.context)
    during = (log.sample_times() >= result.t_start) & (log.sample_times() <= result.t_end)
    lowest = min(hard_cell.controller.ik.ball_center(q)[2] for q in log.data()[:, during].T)
    clearance = hard_cell.controller.ik.clearance
    assert BALL_RADIUS + clearance - 1e-3 <= lowest <= point[2] + BALL_RADIUS


def test_unreachable_target_does_not_move_the_arm(hard_cell):
    status = hard_cell.controller.GetOutputPort("status").Eval(hard_cell.controller_context)
    assert isinstance(status, ControllerStatus)
    assert status.mode == "idle"
    before = hard_cell.context.get_time()
    result = hard_cell.probe(ProbeTarget(2, 2, (-1.6, 0.0, 0.1), "x-"))
    assert result.status == "unreachable"
    assert result.t_end - before < 0.01
    assert hard_cell.ball_outside_block()


def test_timeout_retracts_and_ends_the_probe(tmp_path):
    # Travel (one direct leg) takes ~0.8 s and the approach ~2.2 s (measured): a 2 s timeout
    # strikes during the approach.
    scenario = make_scenario(write_block(tmp_path / "b.sdf", 3.0e6))
    cell = Cell(scenario, ProbeProtocol(timeout_s=2.0))
    result = cell.probe(ProbeTarget(0, 1, FACE_TARGETS["z-"], "z-"))
    assert result.status == "timeout"
    assert result.extra["time_approach_s"] > 0
    assert result.t_end - result.t_start < 2.0 + 1.5
    assert cell.ball_outside_block()


def test_bad_period_raises():
    with pytest.raises(ValueError, match="period"):
        ProbeController(ProbeControllerConfig(period=0.0))


@pytest.fixture(scope="module")
def wrong_surface(tmp_path_factory):
    """A z- target on the block's top with a 2 mm slow zone (std 0), expected right, 5 mm
    too high (the surface is farther) and 5 mm too low (nearer: met at the fast speed)."""
    sdf = write_block(tmp_path_factory.mktemp("wrong") / "block.sdf", 3.0e6)
    cell = Cell(make_scenario(sdf))
    out = {}
    for index, offset in enumerate((0.0, 0.005, -0.005)):
        point = np.array(FACE_TARGETS["z-"]) + np.array([0.0, 0.0, offset])
        out[offset] = cell.probe(ProbeTarget(index, 1, point, "z-", surface_std=0.0))
    return out


@pytest.mark.parametrize("offset", [0.005, -0.005])
def test_a_wrong_expected_surface_is_still_caught_at_the_threshold(wrong_surface, offset):
    right, wrong = wrong_surface[0.0], wrong_surface[offset]
    assert right.status == wrong.status == "ok"
    assert right.extra["approach_slow_mm"] == wrong.extra["approach_slow_mm"] == 2.0
    # The nearer surface is met at the fast speed, read late (0.24 mm deep at 50 mm/s), so the
    # controller backs off and approaches it again slowly.
    assert wrong.extra["approach_backoffs"] == (1 if offset < 0 else 0)
    assert right.extra["approach_backoffs"] == 0
    assert abs(wrong.contact_point[2] - right.contact_point[2]) < 1e-4
    assert wrong.hardness_n_per_mm == pytest.approx(right.hardness_n_per_mm, rel=0.02)
    assert abs(wrong.displacement_mm[0]) < 0.1
    # The farther surface costs 5 mm more at the slow 5 mm/s.
    if offset > 0:
        assert wrong.extra["time_approach_s"] > right.extra["time_approach_s"] + 0.9
