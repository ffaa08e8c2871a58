"""Configuration of the real cell: the UR5e, the load cell, the force watchdog and the camera.

Read from the scenario YAML by Drake's ``yaml_load_typed`` (no ``from __future__ import
annotations`` here: it reads the field types). Units: metres, radians, seconds, newtons, Hz.

Safety-relevant settings have no default (``None`` until given): the controller's address,
the serial port and what is read from it, the stylus TCP and payload, the camera extrinsics,
the force limit, every timeout and the speed and stop limits. A default there would be a
guess about a particular cell (a missing ``robot.ip`` once meant 192.168.1.10, an arm nobody
named); ``hardware/cell.yaml`` documents each one, leaves the cell's own address, port and
extrinsics blank and is copied and filled in. Settings that fail safe when wrong (rates,
servo smoothing, image size) keep defaults. Every error is a :class:`ConfigError`, one line
naming the key and the value.

Length: ~420 lines because it is the whole hardware schema, one dataclass per YAML section with
its checks, read by ``yaml_load_typed`` in one place.
"""

import dataclasses as dc
import ipaddress
import math
import typing
from pathlib import Path

from pydrake.common.schema import Transform
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from hardprobe.yaml_check import POSE_FORMAT, SchemaError, check_value, is_transform, parse_yaml

PROTOCOLS = ("ascii", "modbus")
CAMERA_BACKENDS = ("replay", "realsense", "percipio")


class ConfigError(ValueError):
    """A missing or wrong hardware setting; the message is one line naming key and value."""


def _is_number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _type_error(key: str, annotation, value) -> str | None:
    """Why ``value`` cannot be the setting ``key`` of type ``annotation``, or None."""
    args = typing.get_args(annotation)
    optional = type(None) in args
    if optional:
        (annotation,) = [a for a in args if a is not type(None)]
    if value is None:
        return None if optional else f"{key} needs a value"
    if is_transform(annotation):
        if isinstance(value, Transform):
            return None
        try:
            check_value(annotation, value, key)
        except SchemaError as error:
            return str(error)
        return None
    if typing.get_origin(annotation) is list:
        ok = isinstance(value, list) and all(map(_is_number, value))
        return None if ok else f"{key} must be a list of finite numbers, got {value!r:.80}"
    if annotation is float and not _is_number(value):
        return f"{key} must be a finite number, got {value!r:.80}"
    if annotation is int and not (isinstance(value, int) and not isinstance(value, bool)):
        return f"{key} must be a whole number, got {value!r:.80}"
    if annotation is str and not isinstance(value, str):
        return f"{key} must be text, got {value!r:.80}"
    return None


class _Section:
    """Shared checks of a config section: value types, the required settings, ranges."""

    #: Dotted name of the section in the scenario (``hardware.robot``).
    PREFIX: typing.ClassVar[str] = "hardware"
    #: Settings without a default, with what they are (for the "required" message).
    REQUIRED: typing.ClassVar[dict[str, str]] = {}

    def __post_init__(self) -> None:
        self.validate()

    def required(self) -> dict[str, str]:
        return self.REQUIRED

    def validate(self, complete: bool = False) -> None:
        """Raises ConfigError for a wrongly typed or out-of-range setting; with ``complete``
        then also for a required one not given (yaml_load_typed skips __post_init__)."""
        self._check_values()
        if complete:
            self._check_complete()

    def _check_values(self) -> None:
        for f in dc.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, _Section):
                value._check_values()
            elif error := _type_error(f"{self.PREFIX}.{f.name}", f.type, value):
                raise ConfigError(error)
        self._check_ranges()

    def _check_complete(self) -> None:
        for f in dc.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, _Section):
                value._check_complete()
        for name, what in self.required().items():
            if getattr(self, name) is None:
                raise ConfigError(f"{self.PREFIX}.{name} is required ({what}) and has no default")

    def _check_ranges(self) -> None:
        """Range checks of the settings that are given."""

    def _given(self, *names: str) -> bool:
        return all(getattr(self, name) is not None for name in names)

    def _positive(self, *names: str) -> None:
        for name in names:
            value = getattr(self, name)
            if value is not None and not value > 0:
                raise ConfigError(f"{self.PREFIX}.{name} must be > 0, got {value}")

    def _length(self, name: str, n: int, what: str) -> None:
        value = getattr(self, name)
        if value is not None and len(value) != n:
            raise ConfigError(f"{self.PREFIX}.{name} needs {n} numbers {what}, got {value}")


@dc.dataclass
class RobotConfig(_Section):
    """The UR5e e-Series controller reached over ``ur_rtde``.

    ``tcp`` is the ball centre in the flange frame (UR pose vector; the shipped offset bracket:
    70 mm off the flange axis, 80 mm out); ``payload_mass``/``payload_cog`` are the bracket,
    cell and stylus and their centre of mass (``models/stylus.sdf``). ``stale_timeout`` is how
    late the controller's newest packet may be (its timestamp standing still or falling behind
    the host clock) before the data counts as stale.
    ``watchdog_min_frequency`` configures the controller-side RTDE input watchdog: if the host
    stops writing for 1/f seconds, the controller stops the program and the arm (the stop of
    last resort on a dead link); the supervisor, which writes, must run faster.
    """

    PREFIX: typing.ClassVar[str] = "hardware.robot"
    REQUIRED: typing.ClassVar[dict[str, str]] = {
        "ip": "the UR controller's IP address",
        "tcp": "the ball centre in the flange frame, UR pose [x, y, z, rx, ry, rz]",
        "payload_mass": "kg on the flange",
        "payload_cog": "the payload's centre of mass in the flange frame, m",
        "stale_timeout": "s the controller data may be late",
        "watchdog_min_frequency": "Hz of the controller's RTDE input watchdog",
        "max_joint_speed": "rad/s cap of servoJ targets",
        "stop_deceleration": "rad/s^2 of a commanded stop",
    }

    ip: str | None = None
    connect_timeout: float = 2.0
    rtde_frequency: float = 500.0
    stale_timeout: float | None = None
    watchdog_min_frequency: float | None = None
    supervisor_rate: float = 250.0
    tcp: list[float] | None = None
    payload_mass: float | None = None
    payload_cog: list[float] | None = None
    max_joint_speed: float | None = None
    servo_lookahead_time: float = 0.1
    servo_gain: float = 300.0
    stop_deceleration: float | None = None

    def _check_ranges(self) -> None:
        if self.ip is not None:
            try:
                ipaddress.ip_address(self.ip)
            except ValueError:
                raise ConfigError(
                    f"{self.PREFIX}.ip must be an IPv4/IPv6 address, got {self.ip!r:.80}"
                ) from None
        self._positive("connect_timeout", "rtde_frequency", "stale_timeout", "supervisor_rate")
        self._positive("watchdog_min_frequency", "max_joint_speed", "stop_deceleration")
        self._length("tcp", 6, "(UR pose [x, y, z, rx, ry, rz])")
        self._length("payload_cog", 3, "([x, y, z], m)")
        if self.payload_mass is not None and not 0 <= self.payload_mass <= 5.0:
            raise ConfigError(
                f"{self.PREFIX}.payload_mass must be in [0, 5] kg (UR5e), got {self.payload_mass}"
            )
        if self.max_joint_speed is not None and self.max_joint_speed > math.pi:
            raise ConfigError(
                f"{self.PREFIX}.max_joint_speed {self.max_joint_speed} exceeds the UR5e's pi rad/s"
            )
        if not 0.03 <= self.servo_lookahead_time <= 0.2:
            raise ConfigError(
                f"{self.PREFIX}.servo_lookahead_time must be in [0.03, 0.2] s, got "
                f"{self.servo_lookahead_time}"
            )
        if not 100 <= self.servo_gain <= 2000:
            raise ConfigError(
                f"{self.PREFIX}.servo_gain must be in [100, 2000], got {self.servo_gain}"
            )
        if self._given("watchdog_min_frequency") and (
            self.supervisor_rate < 2 * self.watchdog_min_frequency
        ):
            raise ConfigError(
                f"{self.PREFIX}.supervisor_rate {self.supervisor_rate} Hz must be at least twice"
                f" watchdog_min_frequency ({self.watchdog_min_frequency} Hz): it kicks the watchdog"
            )


@dc.dataclass
class LoadCellHardwareConfig(_Section):
    """The load-cell transmitter on a serial line (USB-RS485 / RS232 adapter).

    ``protocol``: ``ascii`` (send ``ascii_query`` + CR LF, read one number a line) or
    ``modbus`` (RTU, function ``modbus_function`` reading a signed 32-bit value, high word first,
    at ``register`` of ``slave_address``; all three required: a wrong register could read a
    steady value that tares to 0 N and hides an overload). Force (N) = ``sign *
    newtons_per_raw * (raw - tare)``; the tare is the mean of ``tare_samples`` readings taken at
    start with the stylus free. A read taking longer than ``timeout`` or a poll rate below
    ``min_rate_hz`` is a fault.
    """

    PREFIX: typing.ClassVar[str] = "hardware.load_cell"
    REQUIRED: typing.ClassVar[dict[str, str]] = {
        "port": "the transmitter's serial device, e.g. /dev/ttyUSB0",
        "protocol": f"one of {', '.join(PROTOCOLS)}",
        "newtons_per_raw": "N per raw unit, the cell's calibration",
        "sign": "+1 or -1: compression reads positive",
        "timeout": "s a read may take",
        "min_rate_hz": "the poll rate below which the cell faults",
    }
    MODBUS_REQUIRED: typing.ClassVar[dict[str, str]] = {
        "slave_address": "the transmitter's Modbus address",
        "register": "the first register of the force value",
        "modbus_function": "3 (holding) or 4 (input registers)",
    }

    port: str | None = None
    protocol: str | None = None
    baud: int = 115200
    timeout: float | None = None
    slave_address: int | None = None
    register: int | None = None
    modbus_function: int | None = None
    ascii_query: str = "READ"
    newtons_per_raw: float | None = None
    sign: float | None = None
    tare_samples: int = 50
    poll_hz: float = 250.0
    min_rate_hz: float | None = None

    def required(self) -> dict[str, str]:
        if self.protocol == "modbus":
            return {**self.REQUIRED, **self.MODBUS_REQUIRED}
        return self.REQUIRED

    def _check_ranges(self) -> None:
        if self.protocol is not None and self.protocol not in PROTOCOLS:
            raise ConfigError(
                f"{self.PREFIX}.protocol must be one of {PROTOCOLS}, got {self.protocol!r}"
            )
        if self.port is not None and not self.port.strip():
            raise ConfigError(f"{self.PREFIX}.port is empty")
        if self.sign is not None and self.sign not in (1.0, -1.0):
            raise ConfigError(f"{self.PREFIX}.sign must be +1 or -1, got {self.sign}")
        if self.modbus_function is not None and self.modbus_function not in (3, 4):
            raise ConfigError(
                f"{self.PREFIX}.modbus_function must be 3 (holding) or 4 (input), got "
                f"{self.modbus_function}"
            )
        if self.slave_address is not None and not 1 <= self.slave_address <= 247:
            raise ConfigError(
                f"{self.PREFIX}.slave_address must be in [1, 247], got {self.slave_address}"
            )
        if self.register is not None and not 0 <= self.register <= 65534:
            raise ConfigError(f"{self.PREFIX}.register must be in [0, 65534], got {self.register}")
        self._positive("baud", "timeout", "newtons_per_raw", "poll_hz", "min_rate_hz")
        self._positive("tare_samples")
        if self.min_rate_hz is not None and self.min_rate_hz > self.poll_hz:
            raise ConfigError(
                f"{self.PREFIX}.min_rate_hz {self.min_rate_hz} cannot exceed poll_hz {self.poll_hz}"
            )


@dc.dataclass
class ForceWatchdogConfig(_Section):
    """The independent over-force watchdog: stops the arm when |force| exceeds ``limit``.

    It runs in its own thread at ``rate`` and also trips when the newest cell sample is older
    than ``max_sample_age`` (a dead cell must not hide an overload). The probe controller's own
    8 N press limit (docs/design.md §4) acts first; this is the backstop, under the cell's capacity.
    """

    PREFIX: typing.ClassVar[str] = "hardware.force_watchdog"
    REQUIRED: typing.ClassVar[dict[str, str]] = {
        "limit": "N of |force| that stops the arm",
        "max_sample_age": "s: an older force sample trips the watchdog",
    }

    limit: float | None = None
    rate: float = 500.0
    max_sample_age: float | None = None

    def _check_ranges(self) -> None:
        self._positive("limit", "rate", "max_sample_age")
        if self.max_sample_age is not None and self.rate * self.max_sample_age < 2:
            raise ConfigError(
                f"{self.PREFIX}.rate {self.rate} Hz checks less than twice per max_sample_age "
                f"({self.max_sample_age} s)"
            )


@dc.dataclass
class CameraHardwareConfig(_Section):
    """The depth camera behind ``camera.point_cloud``.

    ``backend``: ``replay`` (a PLY/PCD capture in ``file``, always available), ``realsense``
    (``pyrealsense2``) or ``percipio`` (its Python SDK, ``pcammls``). ``X_WC`` is the camera
    pose in the world frame W (extrinsics, required: the targets the arm moves to are computed
    from it), a Drake ``schema.Transform`` (``rotation: !Rpy {deg: [...]}``); points are
    captured in the camera frame C (m) and published in W. ``serial`` picks a device ("" = first).
    """

    PREFIX: typing.ClassVar[str] = "hardware.camera"
    REQUIRED: typing.ClassVar[dict[str, str]] = {
        "X_WC": f"the camera pose in the world frame, {POSE_FORMAT}",
    }

    backend: str = "replay"
    file: str = ""
    X_WC: Transform | None = None
    serial: str = ""
    width: int = 640
    height: int = 480
    depth_range: list[float] = dc.field(default_factory=lambda: [0.15, 2.0])

    def __getstate__(self) -> dict:
        """Pickles ``X_WC`` as its YAML (the cell process gets the config; a pydrake
        ``Transform`` does not pickle)."""
        state = dict(self.__dict__)
        if isinstance(self.X_WC, Transform):
            state["X_WC"] = yaml_dump_typed(self.X_WC)
        return state

    def __setstate__(self, state: dict) -> None:
        if isinstance(state.get("X_WC"), str):
            state = {**state, "X_WC": yaml_load_typed(schema=Transform, data=state["X_WC"])}
        self.__dict__.update(state)

    def _check_ranges(self) -> None:
        if self.backend not in CAMERA_BACKENDS:
            raise ConfigError(
                f"{self.PREFIX}.backend must be one of {CAMERA_BACKENDS}, got {self.backend!r}"
            )
        self._length("depth_range", 2, "[near, far] (m)")
        self._positive("width", "height")
        near, far = self.depth_range
        if not 0 <= near < far:
            raise ConfigError(f"{self.PREFIX}.depth_range needs 0 <= near < far, got {[near, far]}")


@dc.dataclass
class HardwareProtocolConfig(_Section):
    """Probe-protocol values of this cell that replace the shared
    :class:`hardprobe.probing.protocol.ProbeProtocol`'s (same names and units) on the hardware
    driver: the speeds not yet verified on the arm, kept slower. A setting left out (None)
    runs the shared protocol's value; the session spec's ``protocol`` cannot override one
    given here (:meth:`overrides`)."""

    PREFIX: typing.ClassVar[str] = "hardware.protocol"

    joint_speed_rad_s: float | None = None
    joint_accel_rad_s2: float | None = None
    fast_speed_mm_s: float | None = None
    approach_min_mm: float | None = None
    press_speed_mm_s: float | None = None
    retract_speed_mm_s: float | None = None
    line_accel_mm_s2: float | None = None
    press_accel_mm_s2: float | None = None
    tare_settle_s: float | None = None

    def _check_ranges(self) -> None:
        self._positive(*(f.name for f in dc.fields(self)))

    def overrides(self) -> dict[str, float]:
        """The ProbeProtocol fields this cell sets (name: value)."""
        return {
            f.name: float(getattr(self, f.name))
            for f in dc.fields(self)
            if getattr(self, f.name) is not None
        }


@dc.dataclass
class HardwareConfig(_Section):
    """The real cell. ``control_period`` is the station's I/O period (s): robot polling,
    servoJ commands and force publishing happen once per period. ``cell_priority`` is the
    SCHED_FIFO priority (1-99) of the cell process, which runs the device I/O and the safety
    loops; 0 keeps normal scheduling. Without the right to it (root, CAP_SYS_NICE or an
    ``rtprio`` limit) the cell process runs at normal priority and the station warns.

    Constructed without arguments (the ``hardware`` section of a sim scenario) it holds no
    cell; :meth:`validate` with ``complete=True`` (the station does it before connecting) names
    the first required setting missing."""

    robot: RobotConfig = dc.field(default_factory=RobotConfig)
    load_cell: LoadCellHardwareConfig = dc.field(default_factory=LoadCellHardwareConfig)
    force_watchdog: ForceWatchdogConfig = dc.field(default_factory=ForceWatchdogConfig)
    camera: CameraHardwareConfig = dc.field(default_factory=CameraHardwareConfig)
    protocol: HardwareProtocolConfig = dc.field(default_factory=HardwareProtocolConfig)
    control_period: float = 0.008
    cell_priority: int = 20

    def _check_ranges(self) -> None:
        self._positive("control_period")
        if not 0 <= self.cell_priority <= 99:
            raise ConfigError(
                f"hardware.cell_priority must be in [0, 99], got {self.cell_priority}"
            )


def check_hardware_section(section, source: str) -> None:
    """Checks the raw YAML tree of a ``hardware:`` section (``yaml_check.parse_yaml``) before
    ``yaml_load_typed`` reads it: every key known, every value of its type. Raises ConfigError
    ``"<source>: hardware.<key> ..."``, one line, instead of a parser's error without the key."""
    try:
        _check_tree(HardwareConfig, section, "hardware")
    except ConfigError as error:
        raise ConfigError(f"{source}: {error}") from None


def _check_tree(cls, data, prefix: str) -> None:
    if data is None:
        return
    if not isinstance(data, dict):
        raise ConfigError(f"{prefix} must be a mapping of settings, got {data!r:.80}")
    fields = {f.name: f for f in dc.fields(cls)}
    for key, value in data.items():
        if key not in fields:
            raise ConfigError(f"{prefix}.{key} is not a setting (known: {', '.join(fields)})")
        kind = fields[key].type
        if dc.is_dataclass(kind):
            _check_tree(kind, value, f"{prefix}.{key}")
        elif error := _type_error(f"{prefix}.{key}", kind, value):
            raise ConfigError(error)


def load_hardware_config(
    filename: str | Path | None = None, *, data: str | None = None
) -> HardwareConfig:
    """Reads the ``hardware:`` section of a scenario (a YAML file, or ``data`` text) as a
    complete HardwareConfig: every required setting given, every value checked.

    Errors are one-line ConfigErrors naming the file (or ``<text>``), the key and the value: a
    missing file, YAML that does not parse (with its line and column), an unknown key, a value
    of the wrong type, a required setting left out. ``hardware/cell.yaml`` itself is the
    documented template, not a cell: it leaves the cell's address, port and extrinsics blank.
    """
    if (filename is None) == (data is None):
        raise TypeError("load_hardware_config needs a filename or data, not both")
    source = "<text>" if data is not None else str(filename)
    if data is None:
        path = Path(filename)
        if not path.is_file():
            raise ConfigError(f"{source}: hardware config does not exist or is not a file")
        try:
            data = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            raise ConfigError(f"{source}: not UTF-8 text (is it a YAML file?)") from None
    try:
        tree = parse_yaml(data, source)
    except SchemaError as error:
        raise ConfigError(str(error)) from None
    if not isinstance(tree, dict) or not isinstance(tree.get("hardware"), dict):
        raise ConfigError(f"{source}: no `hardware:` section (a mapping) in it")
    check_hardware_section(tree["hardware"], source)
    config = yaml_load_typed(schema=HardwareConfig, data=data, child_name="hardware")
    try:
        config.validate(complete=True)
    except ConfigError as error:
        raise ConfigError(f"{source}: {error}") from None
    return config
