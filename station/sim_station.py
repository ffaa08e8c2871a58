"""The simulated cell: UR5e + load cell + stylus on a table, a compliant object, a depth camera.

Built as one Diagram whose exported ports are exactly the station contract of docs/design.md §3
(``ur5e.position`` in; ``ur5e.position_measured``, ``ur5e.velocity_estimated``,
``stylus.force``, ``camera.depth_image``, ``camera.point_cloud`` out), plus the plant's own
"cheat" ports (``contact_results``, ``body_poses``, ``query_object``,
``reaction_forces``) that only ``station/`` and tests may use.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (
    CollisionFilterDeclaration,
    MakeRenderEngineVtk,
    Meshcat,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    RenderEngineVtkParams,
    Role,
)
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant
from pydrake.multibody.tree import PdControllerGains
from pydrake.perception import BaseField, DepthImageToPointCloud
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import Context, Diagram, DiagramBuilder
from pydrake.systems.primitives import (
    ConstantValueSource,
    Demultiplexer,
    StateInterpolatorWithDiscreteDerivative,
)
from pydrake.systems.sensors import RgbdSensor

from hardprobe.frames import BALL_RADIUS
from hardprobe.models.ball_mesh import ball_shape
from hardprobe.models.cell import UR5E_JOINTS, add_cell
from hardprobe.models.objects import add_object
from hardprobe.station.depth_noise import DepthNoise
from hardprobe.station.scenario import Scenario
from hardprobe.systems.joint_speed_limit import make_joint_speed_limit
from hardprobe.systems.stylus_force_sensor import StylusForceSensor

#: The render engine's name in the default scenario (``camera.renderer_name``).
RENDERER = "vtk"


def set_arm_servo(plant: MultibodyPlant, arm, scenario: Scenario) -> None:
    """Gives each UR5e actuator the implicit joint PD of the scenario (the position servo)."""
    for name, kp, kd in zip(UR5E_JOINTS, scenario.arm.kp, scenario.arm.kd, strict=True):
        actuator = plant.GetJointActuatorByName(f"{name}_motor", arm)
        actuator.set_controller_gains(PdControllerGains(p=kp, d=kd))


def make_sim_station(scenario: Scenario, meshcat: Meshcat | None = None) -> Diagram:
    """The simulated station Diagram (docs/design.md §3 ports), optionally drawn in ``meshcat``."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(scenario.plant_config, builder)
    plant.set_name("plant")
    arm = add_cell(plant, scenario.cell_layout())
    add_object(plant, scene_graph, scenario.object)
    _set_ball_mesh(plant, scene_graph, scenario.ball_resolution_hint)
    set_arm_servo(plant, arm, scenario)
    plant.Finalize()
    _filter_base_on_table(plant, scene_graph, arm)
    q0 = np.asarray(scenario.arm.initial_q, dtype=float)
    plant.SetDefaultPositions(arm, q0)

    # Position servo: commanded q -> each joint's target at most at its speed limit (as the
    # real cell's driver and the UR5e) -> desired state (q, finite-difference v) for the joint
    # PD, and gravity compensation as feed-forward torque.
    speed_limit = builder.AddNamedSystem(
        "ur5e.joint_speed_limit",
        make_joint_speed_limit(q0, _joint_speed_limits(plant, arm), scenario.arm.command_period),
    )
    interpolator = builder.AddNamedSystem(
        "ur5e.command_interpolator",
        StateInterpolatorWithDiscreteDerivative(
            6, scenario.arm.command_period, suppress_initial_transient=True
        ),
    )
    builder.Connect(speed_limit.get_output_port(), interpolator.get_input_port())
    builder.Connect(interpolator.get_output_port(), plant.get_desired_state_input_port(arm))
    gravity = builder.AddNamedSystem(
        "ur5e.gravity_compensation",
        InverseDynamics(plant, InverseDynamics.InverseDynamicsMode.kGravityCompensation),
    )
    builder.Connect(plant.get_state_output_port(arm), gravity.get_input_port_estimated_state())
    builder.Connect(gravity.get_output_port(), plant.get_actuation_input_port(arm))
    builder.ExportInput(speed_limit.get_input_port(), "ur5e.position")

    demux = builder.AddNamedSystem("ur5e.state_demux", Demultiplexer([6, 6]))
    builder.Connect(plant.get_state_output_port(arm), demux.get_input_port())
    builder.ExportOutput(demux.get_output_port(0), "ur5e.position_measured")
    builder.ExportOutput(demux.get_output_port(1), "ur5e.velocity_estimated")

    sensor = builder.AddNamedSystem(
        "stylus.force_sensor", StylusForceSensor(plant, "load_cell_to_stylus", scenario.load_cell)
    )
    builder.Connect(plant.get_reaction_forces_output_port(), sensor.GetInputPort("reaction_forces"))
    builder.Connect(plant.get_body_poses_output_port(), sensor.GetInputPort("body_poses"))
    builder.ExportOutput(sensor.GetOutputPort("force"), "stylus.force")

    _add_camera(builder, plant, scene_graph, scenario)

    builder.ExportOutput(plant.get_contact_results_output_port(), "contact_results")
    builder.ExportOutput(plant.get_body_poses_output_port(), "body_poses")
    builder.ExportOutput(plant.get_reaction_forces_output_port(), "reaction_forces")
    builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")

    if meshcat is not None:
        MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat, MeshcatVisualizerParams(role=Role.kIllustration)
        )
    diagram = builder.Build()
    diagram.set_name("sim_station")
    return diagram


def stop_rendering(station: Diagram, root_context: Context) -> None:
    """Removes the camera's render engine from the sim station's SceneGraph in ``root_context``.

    Call it once T0 is captured (the camera system's first periodic update): a render
    engine's poses are updated on every plant step whether or not
    anything renders (18 % of the cell's CPU with the arm at rest, issue 13). Afterwards
    ``camera.depth_image`` and ``camera.point_cloud`` raise instead of rendering."""
    scene_graph = station.GetSubsystemByName("scene_graph")
    context = scene_graph.GetMyMutableContextFromRoot(root_context)
    sensor = station.GetSubsystemByName("camera.sensor")
    renderer = sensor.default_depth_render_camera().core().renderer_name()
    if scene_graph.HasRenderer(context, renderer):
        scene_graph.RemoveRenderer(context, renderer)


def _joint_speed_limits(plant: MultibodyPlant, arm) -> np.ndarray:
    """The UR5e joints' velocity limits (rad/s, ``ur5e.urdf``: pi), in ``UR5E_JOINTS`` order."""
    upper = plant.GetVelocityUpperLimits()
    return np.array(
        [upper[plant.GetJointByName(name, arm).velocity_start()] for name in UR5E_JOINTS]
    )


def _filter_base_on_table(plant: MultibodyPlant, scene_graph, arm) -> None:
    """Excludes the UR5e's base and shoulder (``base_link``, ``link_1``) from collision with the
    table: link_1's housing cylinder ends on the table top (0 depth, 1e-10 N), which was a point
    contact, and a contact constraint, in every plant step (issue 13)."""
    base = plant.CollectRegisteredGeometries(
        [plant.GetBodyByName(name, arm) for name in ("base_link", "link_1")]
    )
    table = plant.CollectRegisteredGeometries([plant.GetBodyByName("table")])
    scene_graph.collision_filter_manager().Apply(
        CollisionFilterDeclaration().ExcludeBetween(base, table)
    )


def _set_ball_mesh(plant: MultibodyPlant, scene_graph, hint: float) -> None:
    """Gives the stylus ball Drake's sphere tessellation at the scenario's resolution, scaled
    to the sphere (:func:`hardprobe.models.ball_mesh.ball_shape`, docs/design.md §5)."""
    ball = plant.GetBodyByName("stylus")
    for geometry_id in plant.GetCollisionGeometriesForBody(ball):
        scene_graph.ChangeShape(plant.get_source_id(), geometry_id, ball_shape(BALL_RADIUS, hint))


def _add_camera(builder: DiagramBuilder, plant, scene_graph, scenario: Scenario) -> None:
    """The depth camera of Drake's ``CameraConfig`` (``scenario.camera``): an RgbdSensor at
    ``X_PB`` in W rendering depth with a VTK engine named ``renderer_name``, the scenario's
    depth noise, and the point cloud in W."""
    config = scenario.camera
    scene_graph.AddRenderer(config.renderer_name, MakeRenderEngineVtk(RenderEngineVtkParams()))
    _, depth_camera = config.MakeCameras()
    info = depth_camera.core().intrinsics()
    sensor = builder.AddNamedSystem(
        "camera.sensor",
        RgbdSensor(
            plant.GetBodyFrameIdOrThrow(plant.world_body().index()),
            scenario.X_WC() @ config.X_BD.GetDeterministicValue().inverse(),
            depth_camera,
        ),
    )
    builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    noise = builder.AddNamedSystem("camera.depth_noise", DepthNoise(info, scenario.depth_noise))
    builder.Connect(sensor.depth_image_32F_output_port(), noise.get_input_port())
    to_cloud = builder.AddNamedSystem(
        "camera.to_point_cloud", DepthImageToPointCloud(info, fields=BaseField.kXYZs)
    )
    pose_source = builder.AddNamedSystem(
        "camera.pose", ConstantValueSource(AbstractValue.Make(scenario.X_WC()))
    )
    builder.Connect(noise.get_output_port(), to_cloud.depth_image_input_port())
    builder.Connect(pose_source.get_output_port(), to_cloud.camera_pose_input_port())
    builder.ExportOutput(noise.get_output_port(), "camera.depth_image")
    builder.ExportOutput(to_cloud.point_cloud_output_port(), "camera.point_cloud")
