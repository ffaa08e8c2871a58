"""The camera renders T0 once; afterwards the cell simulates with no render engine at all."""

from __future__ import annotations

import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from hardprobe.perception import SegmentationConfig
from hardprobe.station import load_scenario
from hardprobe.station.sim_station import RENDERER, make_sim_station, stop_rendering
from hardprobe.systems.object_cloud_camera import ObjectCloudCamera


@pytest.mark.slow
def test_t0_is_captured_once_and_nothing_renders_while_the_arm_moves():
    scenario = load_scenario(data="depth_noise: {enabled: false}")
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", make_sim_station(scenario))
    camera = builder.AddNamedSystem(
        "camera",
        ObjectCloudCamera(SegmentationConfig(camera_position=scenario.camera_position())),
    )
    builder.Connect(station.GetOutputPort("camera.point_cloud"), camera.get_input_port())
    builder.ExportInput(station.GetInputPort("ur5e.position"), "ur5e.position")
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    q = list(scenario.arm.initial_q)
    diagram.GetInputPort("ur5e.position").FixValue(context, q)
    camera_context = camera.GetMyContextFromRoot(context)
    assert camera.get_output_port().Eval(camera_context) is None

    simulator.AdvanceTo(0.02)
    cloud = camera.get_output_port().Eval(camera_context)
    assert cloud is not None and len(cloud.points) > 200

    stop_rendering(station, context)
    scene_graph = station.GetSubsystemByName("scene_graph")
    assert not scene_graph.HasRenderer(scene_graph.GetMyContextFromRoot(context), RENDERER)
    station_context = station.GetMyContextFromRoot(context)
    with pytest.raises(RuntimeError):
        station.GetOutputPort("camera.point_cloud").Eval(station_context)
    # The arm moves (its first joint by 0.1 rad) while the simulation goes on: any render or
    # camera update would now raise.
    q[0] += 0.1
    diagram.GetInputPort("ur5e.position").FixValue(context, q)
    simulator.AdvanceTo(0.3)
    measured = station.GetOutputPort("ur5e.position_measured").Eval(station_context)
    assert measured[0] == pytest.approx(q[0], abs=0.01)
    assert camera.get_output_port().Eval(camera_context) is cloud
    # Removing it twice is harmless (a resumed run calls it again).
    stop_rendering(station, context)
