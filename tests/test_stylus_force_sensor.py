"""The load-cell model: noise statistics, reproducible by seed, a function of the Context."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from hardprobe.station import load_scenario, make_station
from hardprobe.systems import stylus_force_sensor
from hardprobe.systems.stylus_force_sensor import NOISE_BLOCK, noise_sample


def readings(seed: int, noise: bool = True, duration: float = 0.6) -> np.ndarray:
    """stylus.force at each 500 Hz sample of the arm held still in free air."""
    scenario = load_scenario(
        data=f"load_cell: {{seed: {seed}, noise_enabled: {str(noise).lower()}}}\n"
        "depth_noise: {enabled: false}"
    )
    builder = DiagramBuilder()
    station = builder.AddSystem(make_station(scenario))
    log = LogVectorOutput(station.GetOutputPort("stylus.force"), builder, 1 / 500)
    builder.ExportInput(station.GetInputPort("ur5e.position"), "q")
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.GetInputPort("q").FixValue(context, scenario.arm.initial_q)
    simulator.AdvanceTo(duration)
    # The first 0.1 s: the arm settles under gravity compensation.
    data = log.FindLog(context)
    return data.data()[0][data.sample_times() > 0.1]


def test_noise_depends_only_on_seed_and_index():
    indices = [0, 1, NOISE_BLOCK - 1, NOISE_BLOCK, 3 * NOISE_BLOCK + 7]
    first = [noise_sample(3, i) for i in indices]
    stylus_force_sensor._noise_block.cache_clear()
    backwards = [noise_sample(3, i) for i in reversed(indices)][::-1]
    assert first == backwards
    assert noise_sample(3, 5) != noise_sample(4, 5)
    draws = np.array([noise_sample(0, i) for i in range(3 * NOISE_BLOCK)])
    assert abs(draws.mean()) < 0.05 and draws.std() == pytest.approx(1.0, rel=0.05)
    # Consecutive blocks are not copies of each other.
    assert np.corrcoef(draws[:NOISE_BLOCK], draws[NOISE_BLOCK : 2 * NOISE_BLOCK])[0, 1] < 0.1


@pytest.mark.slow
def test_readings_are_bias_plus_noise_and_reproducible_by_seed():
    config = load_scenario().load_cell
    ideal = readings(0, noise=False)
    a, again, other = readings(0), readings(0), readings(1)
    assert np.abs(ideal).max() < 1e-3
    np.testing.assert_array_equal(a, again)
    assert not np.array_equal(a, other)
    noise = a - ideal
    assert noise.mean() == pytest.approx(config.bias, abs=4 * config.noise_std / np.sqrt(a.size))
    assert noise.std() == pytest.approx(config.noise_std, rel=0.2)
    # Quantised to the resolution.
    np.testing.assert_allclose(a / config.resolution, np.round(a / config.resolution), atol=1e-6)


def test_a_restarted_cell_continues_the_noise_from_its_sample_count():
    """set_sample_count (a resumed session): the next sample takes the noise of that index and
    the count goes on from there; the force output is the reading in the state."""
    scenario = load_scenario(data="depth_noise: {enabled: false}")
    config = scenario.load_cell
    station = make_station(scenario)
    sensor = station.GetSubsystemByName("stylus.force_sensor")
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    station.GetInputPort("ur5e.position").FixValue(context, scenario.arm.initial_q)
    sensor_context = sensor.GetMyMutableContextFromRoot(context)
    sensor.set_sample_count(sensor_context, 12345)
    simulator.AdvanceTo(1e-4)  # the sample at t = 0 only
    # The stylus at rest in the air: no contact force, as the t = 0 sample read it. (Evaluated
    # before AdvanceTo, ideal_force gave the stylus's weight, 0.098 N, which no sample reads.)
    ideal = sensor.ideal_force(sensor_context)
    assert abs(ideal) < 1e-4
    expected = ideal + config.bias + config.noise_std * noise_sample(config.seed, 12345)
    expected = config.resolution * round(expected / config.resolution)
    assert station.GetOutputPort("stylus.force").Eval(context)[0] == pytest.approx(expected)
    assert sensor_context.get_discrete_state(1).GetAtIndex(0) == 12346
