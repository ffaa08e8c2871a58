"""The scenario: everything that configures a cell, loaded from YAML with ``yaml_load_typed``.

One dataclass tree serves the simulated and the real cell (as Drake's ``hardware_sim``
example): ``driver`` picks which station :func:`hardprobe.station.make_station` builds; the
sections that do not apply to that driver are ignored. Drake's idiom throughout: the camera is
Drake's ``CameraConfig``, every pose a ``schema.Transform`` written with ``!Rpy {deg: [...]}``.
Units: metres, degrees in poses, radians in joint angles, newtons, Pa.

A file is checked against the schema before it is read (:mod:`hardprobe.yaml_check`): YAML
that does not parse, an unknown key, a value of the wrong type or a field of the older format
(camera ``position``/``target``, 6-number radian poses) is one :class:`ScenarioError` line
naming the file and the key.
(No ``from __future__ import annotations`` here: ``yaml_load_typed`` reads the field types.)
"""

import dataclasses as dc
from pathlib import Path

from pydrake.common.schema import Rotation, Transform
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.sensors import CameraConfig

from hardprobe.hardware.config import HardwareConfig, check_hardware_section
from hardprobe.models.cell import CellLayout
from hardprobe.models.objects import ObjectConfig
from hardprobe.systems.stylus_force_sensor import LoadCellConfig
from hardprobe.yaml_check import POSE_FORMAT, SchemaError, check_tree, parse_yaml

DEFAULT_SCENARIO = Path(__file__).with_name("default_scenario.yaml")

#: Keys of the older scenario format, and what replaced them (named in the error).
OLD_KEYS = {
    "camera.position": f"the camera's pose is camera.X_PB, {POSE_FORMAT} (Drake's CameraConfig)",
    "camera.target": f"the camera's pose is camera.X_PB, {POSE_FORMAT} (Drake's CameraConfig)",
    "camera.fov_y_deg": "Drake's CameraConfig takes camera.focal: !FovDegrees {y: 45.0}",
    "camera.depth_range": "Drake's CameraConfig takes camera.z_near and camera.z_far (m)",
    "camera.noise": "the depth noise is the top-level section depth_noise",
    "arm.base_pose": f"the arm's base pose is arm.X_WB, {POSE_FORMAT}",
}


class ScenarioError(ValueError):
    """A scenario that cannot be read; the message is one line naming the file and the key."""


def pose(x: float, y: float, z: float, roll: float = 0.0, pitch: float = 0.0, yaw: float = 0.0):
    """A ``schema.Transform`` at (x, y, z) m with roll, pitch, yaw in degrees."""
    return Transform(
        translation=[x, y, z], rotation=Rotation(value=Rotation.Rpy(deg=[roll, pitch, yaw]))
    )


def rigid_transform(X: Transform, name: str) -> RigidTransform:
    """The RigidTransform of a deterministic pose in W (``base_frame`` unset or ``world``)."""
    if X.base_frame not in (None, "", "world"):
        raise ScenarioError(f"{name}.base_frame must be world (or left out), got {X.base_frame!r}")
    if not X.IsDeterministic():
        raise ScenarioError(f"{name} must be a fixed pose, not a random one")
    return X.GetDeterministicValue()


def pose_list(X: RigidTransform) -> tuple[float, ...]:
    """[x, y, z, roll, pitch, yaw] (m, rad) of ``X``, the form of :class:`CellLayout`."""
    rpy = RollPitchYaw(X.rotation()).vector()
    return tuple(float(v) for v in (*X.translation(), *rpy))


@dc.dataclass
class ArmConfig:
    """The UR5e: base pose X_WB in W, start configuration (rad), and the sim's joint servo gains.

    The real UR5e is position controlled; the sim stands in with a stiff joint PD (implicit in
    the discrete solver) plus gravity compensation. Base at x = -0.40 m, yawed by 180 deg so the
    arm extends towards the table centre, reaches all five probe directions around a 20 cm
    object.
    """

    X_WB: Transform = dc.field(default_factory=lambda: pose(-0.40, 0.0, 0.0, yaw=180.0))
    initial_q: list[float] = dc.field(default_factory=lambda: [0.0, -1.9, 1.9, -1.571, -1.571, 0.0])
    kp: list[float] = dc.field(default_factory=lambda: [2e5, 2e5, 1e5, 2e4, 2e4, 2e4])
    kd: list[float] = dc.field(default_factory=lambda: [2e3, 2e3, 1e3, 1e2, 1e2, 1e2])
    #: Period of ``ur5e.position`` commands (s): the UR5e's 500 Hz servo rate. The sim's command
    #: interpolator differentiates at this period; the probe controller runs at it.
    command_period: float = 0.002


@dc.dataclass
class DepthNoiseConfig:
    """Depth error of a Kinect-class camera (docs/design.md §5): axial sigma(z) = base +
    quad (z - z0)^2.

    Edge pixels (a depth jump above ``edge_jump`` to a 4-neighbour) become flying pixels (a depth
    between the two sides) with probability ``flying_pixel_fraction``; ``enabled: false`` renders
    ideal depth. Seeded: the same seed gives the same image.
    """

    enabled: bool = True
    sigma_base: float = 0.0012
    sigma_quad: float = 0.0019
    z0: float = 0.4
    edge_jump: float = 0.01
    flying_pixel_fraction: float = 0.3
    seed: int = 0


def default_camera_config() -> CameraConfig:
    """The fixed depth camera on its tripod, opposite the arm: 640 x 480, 45 deg vertical field
    of view, depth 0.15-2.0 m, at (0.5, 0, 0.45) m looking at (0, 0, 0.02) m (pitched 40.7 deg
    down: Drake's camera frame has +z forward, +x right, +y down). Drake's ``CameraConfig``:
    its ``X_PB`` (``base_frame`` world) is the camera body's pose, ``X_BD`` the depth frame's in
    it; the station renders depth only (``rgb``, ``fps``, ``lcm_bus`` are unused: the camera
    renders once, T0, and publishes no LCM)."""
    config = CameraConfig(
        width=640,
        height=480,
        clipping_near=0.075,
        clipping_far=3.0,
        z_near=0.15,
        z_far=2.0,
        X_PB=pose(0.50, 0.0, 0.45, -130.695531, 0.0, 90.0),
        renderer_name="vtk",
        name="camera",
        rgb=False,
        depth=True,
    )
    config.focal = CameraConfig.FovDegrees(y=45.0)
    return config


def default_plant_config() -> MultibodyPlantConfig:
    """The simulated cell's plant: a 4 ms discrete step with the lagged contact
    approximation. Measured against the 1 ms step (``benchmarks/speed.py probes``, load-cell
    noise off): hardness within 0.6 % per probe, 1.9x less CPU (3.6x with the render engine
    removed after T0). An 8 ms step (issue 13, with the R/5 ball of
    :mod:`hardprobe.models.ball_mesh`: 1.2x less CPU again) read two of the default session's 40
    targets more than 1 % apart (a 0.006 N/mm probe on the lean/fat seam 8.4 % low), 6 ms one
    (7.3 %), so the step stays 4 ms. ``sap`` read 6 % low and ``similar`` was slower (issue 13).
    The arm's commands keep their own period (``ArmConfig.command_period``), which the
    controller and the command interpolator share."""
    return MultibodyPlantConfig(
        time_step=0.004,
        contact_model="hydroelastic_with_fallback",
        discrete_contact_approximation="lagged",
    )


@dc.dataclass
class Scenario:
    """A whole cell. ``driver`` is ``sim`` (hydroelastic simulation) or ``hardware`` (the real
    cell of ``hardware``: UR5e over RTDE, load cell, camera; see ``hardware/cell.yaml``)."""

    driver: str = "sim"
    plant_config: MultibodyPlantConfig = dc.field(default_factory=default_plant_config)
    object: ObjectConfig = dc.field(default_factory=ObjectConfig)
    arm: ArmConfig = dc.field(default_factory=ArmConfig)
    camera: CameraConfig = dc.field(default_factory=default_camera_config)
    depth_noise: DepthNoiseConfig = dc.field(default_factory=DepthNoiseConfig)
    load_cell: LoadCellConfig = dc.field(default_factory=LoadCellConfig)
    #: Mesh resolution of the stylus ball's rigid hydroelastic mesh (m): R/5, Drake's sphere
    #: tessellation scaled to the sphere's volume (:mod:`hardprobe.models.ball_mesh`; every cap
    #: from 1 to 3 mm within 0.3 % of the sphere's, where Drake's R/5 sphere is 4.5 % low at
    #: 1 mm and its R/10 one 1.2 %).
    ball_resolution_hint: float = 0.0005
    hardware: HardwareConfig = dc.field(default_factory=HardwareConfig)

    def __post_init__(self) -> None:
        if self.driver not in ("sim", "hardware"):
            raise ScenarioError(f"driver must be 'sim' or 'hardware', got {self.driver!r}")

    def validate(self) -> None:
        """Raises ScenarioError for settings no cell can be built with (``yaml_load_typed``
        skips ``__post_init__``)."""
        self.__post_init__()
        self.X_WB()
        self.X_WC()
        rigid_transform(self.object.pose, "object.pose")
        camera = self.camera
        if not (camera.width > 0 and camera.height > 0):
            raise ScenarioError(f"camera.width and camera.height must be > 0, got {camera.width}")
        if not 0 < camera.z_near < camera.z_far:
            raise ScenarioError(
                f"camera needs 0 < z_near < z_far, got {camera.z_near} and {camera.z_far}"
            )
        if not 0 < camera.clipping_near < camera.clipping_far:
            raise ScenarioError(
                "camera needs 0 < clipping_near < clipping_far, got "
                f"{camera.clipping_near} and {camera.clipping_far}"
            )

    def X_WB(self) -> RigidTransform:
        """The arm's base pose in W."""
        return rigid_transform(self.arm.X_WB, "arm.X_WB")

    def X_WC(self) -> RigidTransform:
        """The sim camera's depth frame in W (``camera.X_PB`` then ``camera.X_BD``)."""
        X_PB = rigid_transform(self.camera.X_PB, "camera.X_PB")
        return X_PB @ self.camera.X_BD.GetDeterministicValue()

    def cell_layout(self) -> CellLayout:
        """The arm's base pose and the camera's position and aim (a point 1 m along its
        optical axis), for :func:`add_cell`."""
        X_WC = self.X_WC()
        p_WC = X_WC.translation()
        return CellLayout(
            base_pose=pose_list(self.X_WB()),
            camera_position=tuple(float(v) for v in p_WC),
            camera_target=tuple(float(v) for v in p_WC + X_WC.rotation().col(2)),
        )

    def camera_position(self) -> tuple[float, float, float]:
        """p_WC of the camera of this driver (the sim's ``camera`` pose, the real cell's
        calibrated ``hardware.camera.X_WC``), so segmentation orients normals towards it."""
        if self.driver == "sim":
            return tuple(float(v) for v in self.X_WC().translation())
        X_WC = rigid_transform(self.hardware.camera.X_WC, "hardware.camera.X_WC")
        return tuple(float(v) for v in X_WC.translation())

    @property
    def command_period(self) -> float:
        """The period (s) at which this driver's station takes ``ur5e.position`` commands: the
        sim's command interpolator (``arm.command_period``) or the real cell's I/O period
        (``hardware.control_period``). The probe controller steps at it."""
        if self.driver == "sim":
            return float(self.arm.command_period)
        return float(self.hardware.control_period)


def load_scenario(
    filename: str | Path | None = None,
    *,
    data: str | None = None,
    scenario_text: str | None = None,
) -> Scenario:
    """Reads a scenario from a YAML file (default: the shipped ``default_scenario.yaml``) or
    ``data``, then merges ``scenario_text`` (YAML, e.g. ``{depth_noise: {seed: 3}}``) over it,
    as Drake's ``hardware_sim`` does with ``--scenario_text``.

    Keys left out keep the dataclass defaults. Each text is checked first (see the module
    docstring); every error is a :class:`ScenarioError` naming the file (``--scenario-text``
    for the overrides) and the key.
    """
    if data is not None:
        source, text = "<text>", data
    else:
        path = Path(filename) if filename is not None else DEFAULT_SCENARIO
        source = str(path)
        if not path.is_file():
            raise FileNotFoundError(f"scenario file {path} does not exist")
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            raise ScenarioError(f"{source}: not UTF-8 text (is it a YAML file?)") from None
    scenario = _read(text, source, None)
    if scenario_text:
        scenario = _read(scenario_text, "--scenario-text", scenario)
        source = f"{source} with --scenario-text"
    try:
        scenario.validate()
    except ScenarioError as error:
        raise ScenarioError(f"{source}: {error}") from None
    return scenario


def _read(text: str, source: str, defaults: Scenario | None) -> Scenario:
    """``text`` checked against the schema, then read over ``defaults``."""
    try:
        tree = parse_yaml(text, source)
    except SchemaError as error:
        raise ScenarioError(str(error)) from None
    if isinstance(tree, dict) and "hardware" in tree:
        check_hardware_section(tree["hardware"], source)
        tree = {k: v for k, v in tree.items() if k != "hardware"}
    try:
        check_tree(Scenario, tree, "", OLD_KEYS)
    except SchemaError as error:
        raise ScenarioError(f"{source}: {error}") from None
    try:
        if defaults is None:
            return yaml_load_typed(schema=Scenario, data=text)
        return yaml_load_typed(schema=Scenario, data=text, defaults=defaults)
    except (RuntimeError, ValueError, TypeError, AssertionError) as error:
        first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise ScenarioError(f"{source}: {first}") from None


def scenario_yaml(scenario: Scenario) -> str:
    """The whole effective scenario as YAML (Drake's ``yaml_dump_typed``), every default
    written out: what a session ran with."""
    return yaml_dump_typed(scenario)
