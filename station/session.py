"""The session Diagram: station + camera system + GP planner + probe controller, wired once.

Wiring (docs/design.md §1, data flow), the same for the simulated and the hardware
station::

    station.camera.point_cloud -> camera (T0, once) -> planner.object_cloud
    planner.target -> controller.target -> controller.ur5e.position -> station.ur5e.position
    station.ur5e.position_measured, station.stylus.force -> controller
    controller.probe_result -> planner.probe_result

:class:`SessionConfig` holds what a session explores and how (the planner's settings and the
probe protocol); :mod:`hardprobe.station.spec` writes it to a session folder. Running the
Diagram is :mod:`hardprobe.station.runner`'s job.
(No ``from __future__ import annotations``: ``yaml_load_typed`` reads SessionConfig's types.)
"""

import dataclasses as dc
import math
from collections.abc import Callable

from pydrake.geometry import Meshcat
from pydrake.systems.framework import Diagram, DiagramBuilder

from hardprobe.frames import BALL_RADIUS
from hardprobe.perception import SegmentationConfig
from hardprobe.planning.strategies import DEFAULT_STRATEGY
from hardprobe.probing.hardness import CONTACT_LAW_EXPONENT
from hardprobe.probing.protocol import ProbeProtocol
from hardprobe.station import make_station
from hardprobe.station.cell_view import add_measured_cell_view
from hardprobe.station.scenario import Scenario
from hardprobe.systems.gp_planner import GpPlanner
from hardprobe.systems.object_cloud_camera import ObjectCloudCamera
from hardprobe.systems.probe_controller import ProbeController, ProbeControllerConfig


@dc.dataclass
class SessionConfig:
    """What a session explores and how: the planner's counts, strategy and seed, the probe
    protocol, and a cap on the robot (simulated) time per probe before the run is abandoned."""

    num1: int = 10
    num2: int = 30
    strategy: str = DEFAULT_STRATEGY
    seed: int = 0
    protocol: ProbeProtocol = dc.field(default_factory=ProbeProtocol)
    max_time_per_probe: float = 60.0
    #: Lowest ball-centre height of a lateral probe (m): with the offset bracket the IK reaches
    #: side faces from 15 mm up (README, "The cell").
    lateral_min_height: float = 0.015
    #: How far a cloud point may stand in front of a target's facet and not block it (m): 3x the
    #: camera's ~1.3 mm depth noise at the table.
    facet_tolerance: float = 0.004
    #: Radius (m, in x-y) of the smallest top-surface feature the user wants found, or None:
    #: the planner's ``feature_radius`` (a lattice that covers the top within it first; issue 12
    #: round 10). Use it with ``hardness_noise_max``.
    feature_radius: float | None = None
    #: Largest std (ln k) of a reading about GP2's map, or None: the planner's
    #: ``hardness_noise_max`` (0.2 with ``feature_radius`` in issue 12 round 10, so a few hard
    #: probes in a soft pad are not fitted as noise).
    hardness_noise_max: float | None = None

    def validate(self) -> None:
        """Raises ValueError for settings no session can run with (``yaml_load_typed`` skips
        ``__post_init__``, so a loaded config is validated by its loader)."""
        if self.num1 < 0 or self.num2 < 0:
            raise ValueError(f"num1 and num2 must be >= 0, got {self.num1} and {self.num2}")
        if self.num1 + self.num2 == 0:
            raise ValueError("--num1 plus --num2 must be at least 1")
        if not self.max_time_per_probe > 0:
            raise ValueError(f"max_time_per_probe must be > 0 s, got {self.max_time_per_probe}")
        for name in ("feature_radius", "hardness_noise_max"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be > 0 or null, got {value}")
        self.protocol.validate()


@dc.dataclass
class Session:
    """The built session Diagram and its parts."""

    diagram: Diagram
    station: Diagram
    camera: ObjectCloudCamera
    planner: GpPlanner
    controller: ProbeController


def planner_options(config: SessionConfig) -> dict:
    """The keyword arguments of the session's :class:`TwoLayerGpPlanner`."""
    return {
        "num1": config.num1,
        "num2": config.num2,
        "strategy": config.strategy,
        "seed": config.seed,
        "direction_options": {
            "table_clearance": config.lateral_min_height - BALL_RADIUS,
            "facet_tolerance": config.facet_tolerance,
        },
        "feature_radius": config.feature_radius,
        "hardness_noise_max": config.hardness_noise_max,
    }


def probe_controller_config(scenario: Scenario) -> ProbeControllerConfig:
    """The controller's view of ``scenario``: the cell layout, the start joints, the station's
    command period (:attr:`Scenario.command_period`) and the driver's contact law."""
    return ProbeControllerConfig(
        cell=scenario.cell_layout(),
        q_start=tuple(float(v) for v in scenario.arm.initial_q),
        period=scenario.command_period,
        contact_law_exponent=CONTACT_LAW_EXPONENT[scenario.driver],
    )


def cell_protocol(scenario: Scenario, protocol: ProbeProtocol) -> ProbeProtocol:
    """The protocol the cell runs: ``protocol``, with the real cell's ``hardware.protocol``
    values (the speeds not verified on the arm, kept slower; ``hardware/cell.yaml``) over it
    on the hardware driver."""
    if scenario.driver != "hardware":
        return protocol
    overrides = scenario.hardware.protocol.overrides()
    return dc.replace(protocol, **overrides) if overrides else protocol


def build_session(
    scenario: Scenario,
    config: SessionConfig,
    meshcat: Meshcat | None = None,
    station: Diagram | Callable[[], Diagram] | None = None,
) -> Session:
    """Station + camera system + GP planner + probe controller, wired once.

    ``station``: a station with the ports of docs/design.md §3, or a function that builds
    one (the caller owns and closes it, e.g. a hardware station), else ``make_station(scenario,
    meshcat)``. With ``meshcat`` on the real cell (``scenario.driver == "hardware"``) the arm is
    drawn from its measured joints (:mod:`hardprobe.station.cell_view`). The station is built
    last: a hardware station connects, and its device threads start, only after the IK plants
    of the controller are built (that build holds the GIL ~0.2 s).
    """
    builder = DiagramBuilder()
    camera = builder.AddNamedSystem(
        "camera",
        ObjectCloudCamera(SegmentationConfig(camera_position=scenario.camera_position())),
    )
    planner = builder.AddNamedSystem("planner", GpPlanner(**planner_options(config)))
    controller = builder.AddNamedSystem(
        "controller",
        ProbeController(
            probe_controller_config(scenario), protocol=cell_protocol(scenario, config.protocol)
        ),
    )
    if station is None:
        station = make_station(scenario, meshcat)
    elif callable(station) and not isinstance(station, Diagram):
        station = station()
    station = builder.AddNamedSystem("station", station)
    if meshcat is not None and scenario.driver == "hardware":
        add_measured_cell_view(
            builder, station.GetOutputPort("ur5e.position_measured"), scenario, meshcat
        )
    builder.Connect(station.GetOutputPort("camera.point_cloud"), camera.get_input_port())
    builder.Connect(camera.GetOutputPort("object_cloud"), planner.GetInputPort("object_cloud"))
    builder.Connect(camera.GetOutputPort("object_cloud"), controller.GetInputPort("object_cloud"))
    builder.Connect(planner.GetOutputPort("target"), controller.GetInputPort("target"))
    builder.Connect(controller.GetOutputPort("probe_result"), planner.GetInputPort("probe_result"))
    builder.Connect(
        station.GetOutputPort("ur5e.position_measured"),
        controller.GetInputPort("ur5e.position_measured"),
    )
    builder.Connect(station.GetOutputPort("stylus.force"), controller.GetInputPort("stylus.force"))
    builder.Connect(
        controller.GetOutputPort("ur5e.position"), station.GetInputPort("ur5e.position")
    )
    diagram = builder.Build()
    diagram.set_name("hardprobe_session")
    return Session(diagram, station, camera, planner, controller)
