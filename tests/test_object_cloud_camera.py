"""The camera system segments each catalogue object from a rendered frame of the sim station."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from hardprobe.catalogue import CATALOGUE
from hardprobe.models.objects import ObjectConfig, add_object
from hardprobe.perception import SegmentationConfig
from hardprobe.station import load_scenario, make_station
from hardprobe.station.capture import capture_object_cloud
from hardprobe.systems.object_cloud_camera import ObjectCloudCamera


def capture(name: str, noise: bool, voxel_size: float | None = 0.002):
    """Simulates station + camera system for 30 ms; returns (scenario, the captured cloud)."""
    scenario = load_scenario(
        data=f"object: {{name: {name}}}\ndepth_noise: {{enabled: {str(noise).lower()}}}"
    )
    config = SegmentationConfig(camera_position=scenario.camera_position(), voxel_size=voxel_size)
    return scenario, capture_object_cloud(scenario, config, until=0.03)


def test_the_camera_system_has_no_cloud_before_its_capture():
    camera = ObjectCloudCamera(SegmentationConfig())
    assert camera.get_output_port().Eval(camera.CreateDefaultContext()) is None


@pytest.mark.parametrize("captured", [True, False])
def test_a_logged_cloud_is_there_from_the_start_or_taken_by_the_capture(captured):
    """A resumed session's T0: there at time 0 (captured) or from the capture's step at time 0
    on; the frame is never read (the input port is not even connected)."""
    camera = ObjectCloudCamera(SegmentationConfig())
    simulator = Simulator(camera)
    context = simulator.get_mutable_context()
    logged = object()
    camera.set_cloud(context, logged, captured=captured)
    simulator.Initialize()
    assert camera.get_output_port().Eval(context) is (logged if captured else None)
    simulator.AdvanceTo(0.005)
    assert camera.get_output_port().Eval(context) is logged


def true_aabb(name: str):
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(), builder)
    return add_object(plant, scene_graph, ObjectConfig(name=name)).aabb


@pytest.mark.parametrize("name", sorted(CATALOGUE))
def test_segmented_cloud_is_the_object(name):
    scenario, cloud = capture(name, noise=False)
    lo, hi = true_aabb(name)
    points = cloud.points
    assert len(points) > 200
    # No table points: nothing below the object's base, and near z = 0 only inside the footprint.
    assert points[:, 2].min() > -0.001
    low = points[points[:, 2] < 0.001]
    assert np.all((low[:, :2] >= lo[:2] - 0.003) & (low[:, :2] <= hi[:2] + 0.003))
    # The seen part of the object's bounding box: the top and the camera-facing +x side.
    assert points[:, 2].max() == pytest.approx(hi[2], abs=0.003)
    seen_lo, seen_hi = points.min(axis=0), points.max(axis=0)
    assert np.all(seen_lo[:2] >= lo[:2] - 0.003) and np.all(seen_hi[:2] <= hi[:2] + 0.003)
    assert seen_hi[0] == pytest.approx(hi[0], abs=0.003)
    # Normals point out of the object, i.e. towards the camera on every surface it sees.
    to_camera = scenario.X_WC().translation() - points
    assert np.mean(np.sum(cloud.normals * to_camera, axis=1) > 0) > 0.95


def test_capture_is_reproducible():
    _, first = capture("raw_steak", noise=True)
    _, second = capture("raw_steak", noise=True)
    np.testing.assert_array_equal(first.points, second.points)


@pytest.mark.parametrize("name", sorted(CATALOGUE))
def test_segmentation_keeps_the_visible_surface(name):
    """At least 95 % of the rendered points on the object (inside its true box, more than 1 mm
    above the table) survive segmentation (noise off, no voxel down-sampling)."""
    scenario = load_scenario(data=f"object: {{name: {name}}}\ndepth_noise: {{enabled: false}}")
    station = make_station(scenario)
    context = station.CreateDefaultContext()
    station.GetInputPort("ur5e.position").FixValue(context, scenario.arm.initial_q)
    rendered = station.GetOutputPort("camera.point_cloud").Eval(context).xyzs().T
    rendered = rendered[np.all(np.isfinite(rendered), axis=1)]
    lo, hi = true_aabb(name)
    on_object = np.all((rendered >= lo - 1e-4) & (rendered <= hi + 1e-4), axis=1)
    on_object &= rendered[:, 2] > 0.001
    _, cloud = capture(name, noise=False, voxel_size=None)
    kept = np.all((cloud.points >= lo - 1e-4) & (cloud.points <= hi + 1e-4), axis=1)
    kept &= cloud.points[:, 2] > 0.001
    assert kept.sum() >= 0.95 * on_object.sum()
