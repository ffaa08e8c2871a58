"""The hardware station: the real cell behind the same ports as the simulated one.

``make_hardware_station(scenario)`` connects the UR5e (ports probed first), opens and tares
the load cell (the stylus must be free), starts the independent force watchdog, opens the
camera, and returns a :class:`HardwareStation` Diagram with exactly the ports of DESIGN.md 3:

- in: ``ur5e.position`` (6, rad, ur_rtde joint order);
- out: ``ur5e.position_measured`` (6), ``ur5e.velocity_estimated`` (6), ``stylus.force`` (1, N),
  ``camera.depth_image`` (ImageDepth32F, m; 0 x 0 for a replayed cloud), ``camera.point_cloud``
  (PointCloud in W);

plus ``hardware.fault`` (str: empty while healthy, else ``fault:<kind>: <message>``). Nothing
here imports the simulation-only ports. Call :meth:`HardwareStation.close` when done (or use
it as a context manager): it stops the watchdog, the cell, the arm's script and the camera.
"""

from __future__ import annotations

from pydrake.systems.framework import Diagram, DiagramBuilder

from hardprobe.hardware.camera import CameraBackend, X_WC_of, open_camera
from hardprobe.hardware.config import HardwareConfig
from hardprobe.hardware.faults import FaultError
from hardprobe.hardware.force_watchdog import ForceWatchdog
from hardprobe.hardware.load_cell import LoadCell
from hardprobe.hardware.systems import CameraSystem, FaultCombiner, StylusForceSystem, UrArmSystem
from hardprobe.hardware.ur_driver import UrDriver


class HardwareStation(Diagram):
    """The real cell as a Diagram; owns the device drivers (see the module docstring)."""

    def __init__(
        self,
        config: HardwareConfig,
        *,
        driver: UrDriver | None = None,
        cell: LoadCell | None = None,
        camera: CameraBackend | None = None,
    ) -> None:
        super().__init__()
        config.validate()
        self.config = config
        self.driver, self.cell, self.camera, self.watchdog = None, None, None, None
        try:
            self.driver = driver or UrDriver(config.robot)
            if driver is None:
                self.driver.connect()
            self.cell = cell or LoadCell(config.load_cell)
            if self.cell.tare_raw is None:
                self.cell.tare()
            if self.cell.peek() is None:
                self.cell.start()
            self.watchdog = ForceWatchdog(config.force_watchdog, self.cell, self.driver.stop)
            self.watchdog.start()
            self.camera = camera or open_camera(config.camera)
        except BaseException:
            self.close()
            raise
        period = config.control_period
        b = DiagramBuilder()
        arm = b.AddNamedSystem("ur5e", UrArmSystem(self.driver, period))
        force = b.AddNamedSystem("stylus", StylusForceSystem(self.cell, self.driver, period))
        cam = b.AddNamedSystem("camera", CameraSystem(self.camera, X_WC_of(config.camera)))
        faults = b.AddNamedSystem("faults", FaultCombiner(["ur5e", "stylus"]))
        b.Connect(arm.GetOutputPort("fault"), faults.get_input_port(0))
        b.Connect(force.GetOutputPort("fault"), faults.get_input_port(1))
        b.ExportInput(arm.GetInputPort("ur5e.position"), "ur5e.position")
        for system, port in (
            (arm, "ur5e.position_measured"),
            (arm, "ur5e.velocity_estimated"),
            (force, "stylus.force"),
            (cam, "camera.depth_image"),
            (cam, "camera.point_cloud"),
            (faults, "hardware.fault"),
        ):
            b.ExportOutput(system.GetOutputPort(port), port)
        b.BuildInto(self)
        self._arm, self._faults = arm, faults

    def check(self, context) -> None:
        """Raises the station's FaultError (the first one) if ``hardware.fault`` is set."""
        text = self.GetOutputPort("hardware.fault").Eval(context)
        if text:
            fault = self.driver.fault
            raise fault if fault is not None else FaultError(text.split(":")[1], text)

    def close(self) -> None:
        """Stops the watchdog and releases the cell, the arm and the camera (idempotent)."""
        for part, method in (
            (self.watchdog, "stop"),
            (self.cell, "close"),
            (self.driver, "close"),
            (self.camera, "close"),
        ):
            if part is not None:
                getattr(part, method)()
        self.driver, self.cell, self.camera, self.watchdog = None, None, None, None

    def __enter__(self) -> HardwareStation:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def make_hardware_station(scenario) -> HardwareStation:
    """The hardware station of ``scenario.hardware`` (a Scenario) or of a HardwareConfig."""
    config = scenario
    if not isinstance(config, HardwareConfig):
        config = getattr(scenario, "hardware", None)
    if not isinstance(config, HardwareConfig):
        raise ValueError(
            "make_hardware_station needs a HardwareConfig or a scenario with a `hardware:` section"
        )
    return HardwareStation(config)
