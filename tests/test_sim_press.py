"""Quasi-static presses of the stylus into a compliant block, read through ``stylus.force``.

Theory (docs/design.md §5): the hydroelastic force of a rigid ball (R = 2.5 mm) pressed d deep into
a compliant box of modulus E and smallest half-size H is (E/H) times a volume. For d <= R it is the
spherical cap, pi d^2 (R - d/3). Past R, Drake keeps only the contact polygons whose normals
oppose the pressure gradient (the lower hemisphere), so the volume becomes the column under the
lower hemisphere, pi R^2 (d - R) + 2/3 pi R^3: 6 % above the cap formula at 4 mm (measured here;
the cap formula alone fails at 4 mm).
"""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.plant import MultibodyPlant
from pydrake.solvers import Solve
from pydrake.systems.analysis import Simulator

from hardprobe.frames import BALL_RADIUS as R
from hardprobe.models.cell import add_cell
from hardprobe.station import load_scenario, make_station

BLOCK = (0.06, 0.06, 0.04)
H = min(BLOCK) / 2


def cap_volume(d: float) -> float:
    return np.pi * d**2 * (R - d / 3)


def drake_volume(d: float) -> float:
    return cap_volume(d) if d <= R else np.pi * R**2 * (d - R) + 2 / 3 * np.pi * R**3


def ik_ball_down(plant, p_WB, q_seed):
    """Joint positions putting the ball centre at p_WB with the stylus pointing down."""
    ball = plant.GetFrameByName("ball_center")
    ik = InverseKinematics(plant, with_joint_limits=True)
    ik.AddPositionConstraint(ball, [0, 0, 0], plant.world_frame(), p_WB, p_WB)
    ik.AddAngleBetweenVectorsConstraint(ball, [0, 0, 1], plant.world_frame(), [0, 0, -1], 0, 1e-4)
    ik.prog().AddQuadraticErrorCost(np.eye(6), q_seed, ik.q())
    ik.prog().SetInitialGuess(ik.q(), q_seed)
    result = Solve(ik.prog())
    assert result.is_success()
    return result.GetSolution(ik.q())


def press(block_path, modulus_label, depths):
    """Presses at each depth; returns (actual depth, force) pairs from the station's ports."""
    scenario = load_scenario(
        data=f"object: {{name: '{block_path}'}}\n"
        "load_cell: {noise_enabled: false}\ndepth_noise: {enabled: false}"
    )
    station = make_station(scenario)
    ik_plant = MultibodyPlant(0.0)
    add_cell(ik_plant, scenario.cell_layout())
    ik_plant.Finalize()
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    command = station.GetInputPort("ur5e.position")
    stylus = station.GetSubsystemByName("plant").GetBodyByName("stylus").index()
    top = BLOCK[2]
    q = ik_ball_down(ik_plant, [0, 0, top + R + 0.005], np.asarray(scenario.arm.initial_q))
    command.FixValue(context, q)
    simulator.AdvanceTo(1.0)
    samples = []
    for depth in depths:
        q = ik_ball_down(ik_plant, [0, 0, top + R - depth], q)
        command.FixValue(context, q)
        simulator.AdvanceTo(context.get_time() + 0.25)
        X_WS = station.GetOutputPort("body_poses").Eval(context)[stylus]
        actual = top + R - X_WS.multiply([0, 0, 0.05])[2]
        samples.append((actual, station.GetOutputPort("stylus.force").Eval(context)[0]))
    return np.array(samples)


@pytest.mark.slow
def test_press_matches_hydroelastic_theory(write_block):
    E = 200e3
    samples = press(write_block(BLOCK, E), "E", [0.001, 0.002, 0.003, 0.004])
    for depth, force in samples:
        expected = E / H * drake_volume(depth)
        assert force == pytest.approx(expected, rel=0.03), (depth, force, expected)
        if depth <= R:
            assert force == pytest.approx(E / H * cap_volume(depth), rel=0.03)


@pytest.mark.slow
def test_twice_the_modulus_gives_twice_the_slope(write_block):
    depths = np.linspace(0.001, 0.004, 4)
    soft = press(write_block(BLOCK, 100e3, "soft"), "soft", depths)
    hard = press(write_block(BLOCK, 200e3, "hard"), "hard", depths)
    slope_soft = np.polyfit(soft[:, 0], soft[:, 1], 1)[0]
    slope_hard = np.polyfit(hard[:, 0], hard[:, 1], 1)[0]
    assert slope_hard / slope_soft == pytest.approx(2.0, rel=0.03)
