"""The raw object cloud T0 of the simulated cell, captured as a session captures it.

The sim station (the arm held at its start configuration) and the camera system
(:class:`~hardprobe.systems.object_cloud_camera.ObjectCloudCamera`) run for ``until`` s of
simulated time, so its periodic update renders one depth frame and segments it. Used by the
benchmarks and the camera tests, which need T0 without a whole session.
"""

from __future__ import annotations

from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from hardprobe.perception import ObjectCloud, SegmentationConfig
from hardprobe.station.scenario import Scenario
from hardprobe.station.sim_station import make_sim_station
from hardprobe.systems.object_cloud_camera import ObjectCloudCamera


def capture_object_cloud(
    scenario: Scenario, config: SegmentationConfig, until: float = 0.015
) -> ObjectCloud:
    """T0 (points p_W and outward normals, m) of ``scenario``'s object, segmented with
    ``config``; a RuntimeError if the camera system has captured nothing by ``until`` s."""
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", make_sim_station(scenario))
    camera = builder.AddNamedSystem("camera", ObjectCloudCamera(config))
    builder.Connect(station.GetOutputPort("camera.point_cloud"), camera.get_input_port())
    builder.ExportInput(station.GetInputPort("ur5e.position"), "ur5e.position")
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.GetInputPort("ur5e.position").FixValue(context, scenario.arm.initial_q)
    simulator.AdvanceTo(until)
    cloud = camera.get_output_port().Eval(camera.GetMyContextFromRoot(context))
    if cloud is None:
        raise RuntimeError(f"the camera system captured nothing by t = {until} s")
    return cloud
