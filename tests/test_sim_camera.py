"""The simulated depth camera renders the object; its noise has the configured statistics."""

from __future__ import annotations

import numpy as np
import pytest

from hardprobe.station import load_scenario, make_station

STEAK_HEIGHT = 0.025  # raw_steak.sdf


def render(noise: bool):
    scenario = load_scenario(data=f"depth_noise: {{enabled: {str(noise).lower()}}}")
    station = make_station(scenario)
    context = station.CreateDefaultContext()
    station.GetInputPort("ur5e.position").FixValue(context, scenario.arm.initial_q)
    return scenario, station, context


def object_points(cloud: np.ndarray) -> np.ndarray:
    """Points above the table inside the probing area (W)."""
    keep = np.all(np.isfinite(cloud), axis=1)
    cloud = cloud[keep]
    inside = (np.abs(cloud[:, 0]) < 0.15) & (np.abs(cloud[:, 1]) < 0.15) & (cloud[:, 2] > 0.002)
    return cloud[inside]


def test_noise_free_cloud_has_the_object_height():
    _, station, context = render(noise=False)
    cloud = station.GetOutputPort("camera.point_cloud").Eval(context).xyzs().T
    points = object_points(cloud)
    assert len(points) > 2000
    assert points[:, 2].max() == pytest.approx(STEAK_HEIGHT, abs=0.003)


def test_noise_has_the_configured_statistics():
    scenario, station, context = render(noise=True)
    noisy = np.asarray(station.GetOutputPort("camera.depth_image").Eval(context).data)[:, :, 0]
    sensor = station.GetSubsystemByName("camera.sensor")
    sensor_context = sensor.GetMyContextFromRoot(context)
    ideal = np.asarray(sensor.depth_image_32F_output_port().Eval(sensor_context).data)[:, :, 0]
    cfg = scenario.depth_noise
    valid = np.isfinite(ideal) & (ideal > 0)
    # Pixels away from depth jumps carry only the axial noise.
    jump = np.zeros_like(valid)
    with np.errstate(invalid="ignore"):  # inf - inf where neither pixel sees anything
        for axis in (0, 1):
            for shift in (-1, 1):
                jump |= np.abs(np.roll(ideal, shift, axis=axis) - ideal) > cfg.edge_jump
    smooth = valid & ~jump
    sigma = cfg.sigma_base + cfg.sigma_quad * (ideal[smooth] - cfg.z0) ** 2
    residual = (noisy[smooth] - ideal[smooth]) / sigma
    assert abs(residual.mean()) < 0.02
    assert residual.std() == pytest.approx(1.0, rel=0.05)
    # Edge pixels become flying pixels at about the configured rate.
    edges = valid & jump
    flying = np.abs(noisy[edges] - ideal[edges]) > 6 * (cfg.sigma_base + 0.01 * cfg.sigma_quad)
    assert 0.05 < flying.mean() < 2 * cfg.flying_pixel_fraction


def test_capture_is_reproducible_for_a_seed():
    _, station, context = render(noise=True)
    a = np.asarray(station.GetOutputPort("camera.depth_image").Eval(context).data)
    _, station2, context2 = render(noise=True)
    b = np.asarray(station2.GetOutputPort("camera.depth_image").Eval(context2).data)
    np.testing.assert_array_equal(a, b)
