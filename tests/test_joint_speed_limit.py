"""The simulated station's joint speed limit (systems/joint_speed_limit.py): commands within it
pass at once, a far one is followed at the limit, as the real cell's servoJ clip."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from hardprobe.station import load_scenario, make_station
from hardprobe.systems.joint_speed_limit import make_joint_speed_limit

PERIOD = 0.002
Q0 = np.array([0.0, -1.9, 1.9, -1.571, -1.571, 0.0])


def limiter():
    system = make_joint_speed_limit(Q0, np.pi, PERIOD)
    simulator = Simulator(system)
    return system, simulator, simulator.get_mutable_context()


def test_starts_at_q0_and_passes_a_near_command_without_delay():
    system, simulator, context = limiter()
    near = Q0 + np.array([0.005, -0.006, 0.0, 0.002, 0.0, -0.0062])
    system.get_input_port().FixValue(context, near)
    assert np.allclose(system.get_output_port().Eval(context), near, atol=1e-15)
    simulator.AdvanceTo(5 * PERIOD)
    farther = near + 0.004
    system.get_input_port().FixValue(context, farther)
    assert np.allclose(system.get_output_port().Eval(context), farther, atol=1e-15)


def test_a_far_command_is_followed_at_the_speed_limit_per_joint():
    system, simulator, context = limiter()
    jump = np.array([1.0, -0.5, 0.0, 0.1, 0.0, -0.02])
    system.get_input_port().FixValue(context, Q0 + jump)
    step = np.pi * PERIOD
    for k in range(1, 200):
        simulator.AdvanceTo(k * PERIOD)
        # the output at the k-th tick is the (k+1)-th step from q0
        expected = Q0 + np.clip(jump, -(k + 1) * step, (k + 1) * step)
        assert np.allclose(system.get_output_port().Eval(context), expected, atol=1e-12), k
    assert np.allclose(system.get_output_port().Eval(context), Q0 + jump, atol=1e-12)


def test_bad_limits_are_refused():
    with pytest.raises(ValueError, match="max_speed"):
        make_joint_speed_limit(Q0, 0.0, PERIOD)


@pytest.mark.slow
def test_station_follows_a_one_radian_jump_within_the_joint_speed_limit():
    """A 1 rad command on the base joint: the target turns at pi rad/s, the arm follows it (the
    stiff servo overshoots the target's speed by ~40 % after its instant start, 26 % with an
    8 ms plant step; without the limit it turned at 16.5 rad/s) and arrives."""
    scenario = load_scenario(
        data="load_cell: {noise_enabled: false}\ndepth_noise: {enabled: false}"
    )
    station = make_station(scenario)
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    q0 = np.asarray(scenario.arm.initial_q)
    station.GetInputPort("ur5e.position").FixValue(context, q0 + [1.0, 0, 0, 0, 0, 0])
    speeds = []
    for k in range(1, 126):
        simulator.AdvanceTo(k * 0.004)
        speeds.append(abs(station.GetOutputPort("ur5e.velocity_estimated").Eval(context)[0]))
    assert 0.9 * np.pi < max(speeds) < 1.5 * np.pi
    q = station.GetOutputPort("ur5e.position_measured").Eval(context)
    assert np.allclose(q, q0 + [1.0, 0, 0, 0, 0, 0], atol=2e-3)
