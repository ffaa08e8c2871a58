"""Bad input through the session files, the hardware config and the camera capture (issue 15).

A table of inputs a user can hand in. Each case asserts the error type (or, for a probe-log
line, the warning), that the message is one line naming what is wrong (the file and line, or
the key and value), that the good data is kept, and that nothing was written: a refused input
leaves its folder as it was. The CLI's own inputs are tested with the CLI (test_session.py).
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest
import yaml
from fakes.harness import cell_yaml

from hardprobe.hardware.camera import ReplayBackend
from hardprobe.hardware.config import ConfigError, load_hardware_config
from hardprobe.probing.records import ProbeResult, ProbeTarget
from hardprobe.session_files import (
    REJECTED_NAME,
    ProbeLog,
    ProbeLogWarning,
    read_probe_log,
    result_to_record,
    set_aside_bad_records,
    set_aside_faults,
)


def _one_line(message: str) -> str:
    assert message and "\n" not in message, repr(message)
    return message


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def _record(index: int) -> dict:
    target = ProbeTarget(index, 1, [0.01 * index, 0.0, 0.025], "z-")
    d = np.arange(11) * 0.4
    result = ProbeResult(target, "ok", [0.01 * index, 0.0, 0.0248], d, 0.3 * d, 0.3, 0.99, 1.0, 2.0)
    return result_to_record(result)


def _with(**changes) -> str:
    """A probe record (index 1) with ``changes``; a value of ... deletes the key."""
    record = _record(1)
    for key, value in changes.items():
        if value is ...:
            del record[key]
        else:
            record[key] = value
    return json.dumps(record)


# --- probe-log lines: (the bad line as it stands in probes.jsonl, what the message names) ----
BAD_LINES: dict[str, tuple[bytes, str]] = {
    "empty object": (b"{}", "missing keys index"),
    "a JSON list": (b"[1, 2, 3]", "not a JSON object but list"),
    "a JSON string": (b'"probe"', "not a JSON object but str"),
    "a number": (b"42", "not a JSON object but int"),
    "null": (b"null", "not a JSON object but NoneType"),
    "cut short": (_with()[:40].encode(), "not JSON"),
    "binary garbage": (bytes(range(1, 9)) + b"\xfe\xff", "not UTF-8"),
    "latin-1 text": ('{"index": 1, "note": "d\xe9j\xe0"}'.encode("latin-1"), "not UTF-8"),
    "plain text": (b"this is not a probe", "not JSON"),
    "NaN literal": (_with().replace('"fit_r2": 0.99', '"fit_r2": NaN').encode(), "NaN"),
    "Infinity literal": (_with(t_end=1.0).replace("1.0}", "Infinity}").encode(), "Infinity"),
    "number too big": (_with().replace('"t_end": 2.0', '"t_end": 1e999').encode(), "t_end"),
    "missing target": (_with(target=...).encode(), "missing keys target"),
    "missing status": (_with(status=...).encode(), "missing keys status"),
    "negative index": (_with(index=-1).encode(), "index is not a whole number"),
    "float index": (_with(index=1.5).encode(), "index is not a whole number"),
    "text index": (_with(index="1").encode(), "index is not a whole number"),
    "bool index": (_with(index=True).encode(), "index is not a whole number"),
    "phase 3": (_with(phase=3).encode(), "phase is not 1 or 2"),
    "target of 2 numbers": (_with(target=[0.0, 0.0]).encode(), "target is not 3 finite numbers"),
    "target with text": (_with(target=[0.0, "a", 0.0]).encode(), "target is not 3 finite"),
    "target null": (_with(target=None).encode(), "target is not 3 finite numbers"),
    "contact of 4 numbers": (_with(contact_point=[0.0] * 4).encode(), "contact_point is not 3"),
    "direction z+": (_with(direction="z+").encode(), "direction is not one of"),
    "unknown status": (_with(status="great").encode(), "status is not a probe status"),
    "numeric status": (_with(status=1).encode(), "status is not a probe status"),
    "curves of unequal length": (_with(force_n=[0.1, 0.2]).encode(), "displacement_mm has 11"),
    "force not a list": (_with(force_n=0.3).encode(), "force_n is not a list of numbers"),
    "force with text": (_with(force_n=["0.1"] * 11).encode(), "force_n is not a list"),
    "hardness as text": (_with(hardness_n_per_mm="0.3").encode(), "hardness_n_per_mm is not a"),
    "t_start a list": (_with(t_start=[1.0]).encode(), "t_start is not a finite number"),
    "negative cloud index": (_with(cloud_index=-4).encode(), "cloud_index is not a whole"),
    "repeated index": (json.dumps(_record(0)).encode(), "repeats probe index 0 of line 1"),
}


def _result(index: int) -> ProbeResult:
    target = ProbeTarget(index, 1, [0.01 * index, 0.0, 0.025], "z-")
    d = np.arange(11) * 0.4
    return ProbeResult(target, "ok", [0.01 * index, 0.0, 0.0248], d, 0.3 * d, 0.3, 0.99, 1.0, 2.0)


@pytest.mark.parametrize("case", list(BAD_LINES))
def test_a_bad_probe_log_line_is_named_skipped_and_set_aside(case, tmp_path):
    bad, named = BAD_LINES[case]
    path = tmp_path / "probes.jsonl"
    ProbeLog(path).append(_result(0))
    with path.open("ab") as stream:
        stream.write(bad + b"\n")
    ProbeLog(path)  # opening a log writes nothing
    before = _snapshot(tmp_path)
    with pytest.warns(ProbeLogWarning) as caught:
        records = read_probe_log(path)
    assert [r["index"] for r in records] == [0]  # the good record is kept
    (warning,) = caught
    message = _one_line(str(warning.message))
    assert message.startswith(f"{path}:2: ") and named in message, message
    assert _snapshot(tmp_path) == before  # reading writes nothing
    # Setting aside moves the line out verbatim, and the next append follows a good record.
    with pytest.warns(ProbeLogWarning, match=f"set aside in {REJECTED_NAME}"):
        (moved,) = set_aside_bad_records(path)
    assert moved["line"] == 2 and named in moved["reason"]
    rejected = json.loads((tmp_path / REJECTED_NAME).read_text())
    assert rejected["text"] == bad.decode("utf-8", "replace")
    ProbeLog(path).append(_result(2))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert [r["index"] for r in read_probe_log(path)] == [0, 2]


@pytest.mark.parametrize(
    ("case", "make", "error", "named"),
    [
        ("no probes.jsonl", lambda d: d / "probes.jsonl", FileNotFoundError, "does not exist"),
        ("probes.jsonl a folder", lambda d: _mkdir(d / "probes.jsonl"), IsADirectoryError,
         "is a directory"),
    ],
)  # fmt: skip
def test_a_session_folder_without_a_log_file_is_a_clear_error(case, make, error, named, tmp_path):
    path = make(tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    for read in (read_probe_log, set_aside_bad_records, set_aside_faults):
        with pytest.raises(error) as caught:
            read(path)
        message = _one_line(str(caught.value))
        assert str(path) in message and named in message
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def _mkdir(path: Path) -> Path:
    path.mkdir()
    return path


def test_an_edited_log_with_a_fault_before_completed_probes_is_refused_unchanged(tmp_path):
    path = tmp_path / "probes.jsonl"
    records = [_record(i) for i in range(3)]
    records[1]["status"] = "fault:over_force"
    path.write_text("".join(json.dumps(r) + "\n" for r in records))
    before = _snapshot(tmp_path)
    with pytest.raises(ValueError) as caught:
        set_aside_faults(path)
    message = _one_line(str(caught.value))
    assert str(path) in message and "probes [1] precede completed probes" in message
    assert _snapshot(tmp_path) == before


# --- hardware config YAML: (a change to a valid config, what the message names) -------------
def _valid() -> dict:
    return yaml.safe_load(cell_yaml("10.0.0.7", "/dev/ttyUSB3", protocol="modbus"))


DELETE = object()

BAD_SETTINGS: dict[str, tuple[str, object, str]] = {
    # missing required settings: every safety-relevant one
    **{
        f"no {key}": (key, DELETE, f"hardware.{key} is required")
        for key in (
            "robot.ip", "robot.tcp", "robot.payload_mass", "robot.payload_cog",
            "robot.stale_timeout", "robot.watchdog_min_frequency", "robot.max_joint_speed",
            "robot.stop_deceleration", "load_cell.port", "load_cell.protocol",
            "load_cell.newtons_per_raw", "load_cell.sign", "load_cell.timeout",
            "load_cell.min_rate_hz", "load_cell.slave_address", "load_cell.register",
            "load_cell.modbus_function", "force_watchdog.limit", "force_watchdog.max_sample_age",
            "camera.X_WC",
        )
    },
    "ip left blank": ("robot.ip", None, "hardware.robot.ip is required"),
    "ip a number": ("robot.ip", 10, "hardware.robot.ip must be text, got 10"),
    "ip a hostname-ish typo": ("robot.ip", "192.168.1", "robot.ip must be an IPv4/IPv6 address"),
    "ip a list": ("robot.ip", [192, 168], "hardware.robot.ip must be text"),
    "control period fast": (
        "control_period", "fast", "control_period must be a finite number, got 'fast'",
    ),
    "control period zero": ("control_period", 0, "control_period must be > 0, got 0"),
    "tcp of 5 numbers": ("robot.tcp", [0.0] * 5, "robot.tcp needs 6 numbers"),
    "tcp with text": ("robot.tcp", [0.07, "x", 0, 0, 0, 0], "robot.tcp must be a list of finite"),
    "tcp with nan": ("robot.tcp", [math.nan] * 6, "robot.tcp must be a list of finite"),
    "payload nan": (
        "robot.payload_mass", math.nan, "payload_mass must be a finite number, got nan",
    ),
    "payload inf": (
        "robot.payload_mass", math.inf, "payload_mass must be a finite number, got inf",
    ),
    "payload negative": ("robot.payload_mass", -0.08, "payload_mass must be in [0, 5]"),
    "payload as text": ("robot.payload_mass", "80 g", "payload_mass must be a finite number"),
    "payload cog of 2": ("robot.payload_cog", [0.0, 0.0], "robot.payload_cog needs 3 numbers"),
    "stale timeout zero": ("robot.stale_timeout", 0.0, "robot.stale_timeout must be > 0"),
    "stale timeout negative": (
        "robot.stale_timeout", -0.05, "stale_timeout must be > 0, got -0.05",
    ),
    "watchdog nan": (
        "robot.watchdog_min_frequency", math.nan, "watchdog_min_frequency must be a finite",
    ),
    "watchdog faster than the supervisor": (
        "robot.watchdog_min_frequency", 200.0, "supervisor_rate 250.0 Hz must be at least twice",
    ),
    "joint speed above pi": ("robot.max_joint_speed", 4.0, "max_joint_speed 4.0 exceeds"),
    "stop deceleration text": (
        "robot.stop_deceleration", "fast", "stop_deceleration must be a finite number",
    ),
    "servo gain out of range": ("robot.servo_gain", 5000.0, "servo_gain must be in [100, 2000]"),
    "lookahead out of range": (
        "robot.servo_lookahead_time", 1.0, "servo_lookahead_time must be in",
    ),
    "connect timeout bool": (
        "robot.connect_timeout", True, "connect_timeout must be a finite number, got True",
    ),
    "protocol usb": ("load_cell.protocol", "usb", "load_cell.protocol must be one of"),
    "port blank string": ("load_cell.port", " ", "load_cell.port is empty"),
    "sign 2": ("load_cell.sign", 2.0, "load_cell.sign must be +1 or -1, got 2.0"),
    "baud fractional": (
        "load_cell.baud", 9600.5, "load_cell.baud must be a whole number, got 9600.5",
    ),
    "newtons per raw zero": ("load_cell.newtons_per_raw", 0.0, "newtons_per_raw must be > 0"),
    "cell timeout nan": (
        "load_cell.timeout", math.nan, "load_cell.timeout must be a finite number",
    ),
    "min rate above poll rate": ("load_cell.min_rate_hz", 500.0, "min_rate_hz 500.0 cannot exceed"),
    "modbus function 6": ("load_cell.modbus_function", 6, "modbus_function must be 3 (holding)"),
    "slave address 0": ("load_cell.slave_address", 0, "slave_address must be in [1, 247]"),
    "register negative": ("load_cell.register", -1, "load_cell.register must be in [0, 65534]"),
    "tare samples zero": ("load_cell.tare_samples", 0, "tare_samples must be > 0"),
    "force limit negative": ("force_watchdog.limit", -9.0, "force_watchdog.limit must be > 0"),
    "force limit nan": ("force_watchdog.limit", math.nan, "force_watchdog.limit must be a finite"),
    "force limit a bool": (
        "force_watchdog.limit", True, "force_watchdog.limit must be a finite number",
    ),
    "sample age zero": ("force_watchdog.max_sample_age", 0.0, "max_sample_age must be > 0"),
    "watchdog rate too low for the age": ("force_watchdog.rate", 1.0, "checks less than twice"),
    "camera kinect": ("camera.backend", "kinect", "camera.backend must be one of"),
    "X_WC as 6 numbers": ("camera.X_WC", [0.5, 0, 0.45, 0, 0, 0], "camera.X_WC is a pose {"),
    "X_WC text": ("camera.X_WC", "above the table", "camera.X_WC must be a mapping"),
    "X_WC of 2": ("camera.X_WC", {"translation": [0.5, 0]}, "X_WC.translation needs 3 numbers"),
    "depth range reversed": (
        "camera.depth_range", [2.0, 0.15], "depth_range needs 0 <= near < far",
    ),
    "image width zero": ("camera.width", 0, "camera.width must be > 0"),
    "cell priority 100": ("cell_priority", 100, "cell_priority must be in [0, 99], got 100"),
    "cell priority fractional": ("cell_priority", 1.5, "cell_priority must be a whole number"),
    "unknown robot key": ("robot.ipp", "10.0.0.7", "hardware.robot.ipp is not a setting"),
    "unknown section": ("gripper", {"force": 1}, "hardware.gripper is not a setting"),
    "robot not a mapping": ("robot", 5, "hardware.robot must be a mapping of settings, got 5"),
}  # fmt: skip


def _apply(tree: dict, key: str, value) -> None:
    *path, name = key.split(".")
    node = tree["hardware"]
    for part in path:
        node = node[part]
    if value is DELETE:
        del node[name]
    else:
        node[name] = value


def _refused(path: Path, *named: str) -> str:
    before = sorted(p.name for p in path.parent.iterdir())
    with pytest.raises(ConfigError) as caught:
        load_hardware_config(path)
    message = _one_line(str(caught.value))
    assert message.startswith(str(path)), message
    for text in named:
        assert text in message, message
    assert sorted(p.name for p in path.parent.iterdir()) == before
    return message


@pytest.mark.parametrize("case", list(BAD_SETTINGS))
def test_a_bad_hardware_setting_is_one_line_naming_the_file_key_and_value(case, tmp_path):
    key, value, named = BAD_SETTINGS[case]
    tree = _valid()
    _apply(tree, key, value)
    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump(tree))
    _refused(path, named)


def test_the_valid_base_of_the_table_loads(tmp_path):
    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump(_valid()))
    assert load_hardware_config(path).robot.ip == "10.0.0.7"


BAD_FILES: dict[str, tuple[bytes | None, str]] = {
    "missing file": (None, "does not exist or is not a file"),
    "binary garbage": (bytes(range(256)) * 4, "not UTF-8 text"),
    "YAML syntax error": (b"hardware:\n  robot: {ip: 10.0.0.7\n  load_cell: x\n", "not valid YAML"),
    "tab indentation": (b"hardware:\n\trobot: {}\n", "not valid YAML"),
    "empty file": (b"", "no `hardware:` section"),
    "a list": (b"- driver\n- hardware\n", "no `hardware:` section"),
    "no hardware section": (b"driver: hardware\nobject: {name: raw_steak}\n", "no `hardware:`"),
    "hardware null": (b"driver: hardware\nhardware:\n", "no `hardware:` section"),
    "hardware a list": (b"hardware: [1, 2]\n", "no `hardware:` section"),
}


@pytest.mark.parametrize("case", list(BAD_FILES))
def test_a_bad_hardware_config_file_is_one_line_naming_the_file(case, tmp_path):
    data, named = BAD_FILES[case]
    path = tmp_path / "cell.yaml"
    if data is not None:
        path.write_bytes(data)
    message = _refused(path, named)
    if case == "YAML syntax error":
        assert f"{path}:3:" in message  # the line and column of the problem


def test_a_folder_given_as_the_hardware_config_is_refused(tmp_path):
    folder = tmp_path / "cell.yaml"
    folder.mkdir()
    _refused(folder, "does not exist or is not a file")


# --- camera captures (replay backend) ---------------------------------------------------------
def _cloud(path: Path, points) -> Path:
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, float)))
    o3d.io.write_point_cloud(str(path), cloud)
    return path


BAD_CAPTURES = {
    "missing file": (lambda d: d / "t0.ply", FileNotFoundError, "does not exist"),
    "a folder": (lambda d: _mkdir(d / "t0.ply"), ValueError, "is a directory"),
    "wrong suffix": (lambda d: _cloud(d / "t0.xyz", [[0, 0, 0.5]]), ValueError, ".ply or .pcd"),
    "garbage body": (lambda d: _write(d / "t0.ply", b"ply\nformat ascii 1.0\n\x00\xff junk"),
                     ValueError, "holds no points"),
    "text named .pcd": (lambda d: _write(d / "t0.pcd", b"hello\n"), ValueError, "holds no points"),
    "no points": (lambda d: _write(d / "t0.ply", b"ply\nformat ascii 1.0\nelement vertex 0\n"
                                   b"property float x\nproperty float y\nproperty float z\n"
                                   b"end_header\n"), ValueError, "holds no points"),
    "nan points": (lambda d: _cloud(d / "t0.ply", [[0, 0, 0.5], [math.nan, 0, 0.5]]), ValueError,
                   "holds 1 points that are not finite"),
}  # fmt: skip


def _write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


@pytest.mark.parametrize("case", list(BAD_CAPTURES))
def test_a_bad_camera_capture_is_one_line_naming_the_file(case, tmp_path):
    make, error, named = BAD_CAPTURES[case]
    path = make(tmp_path)
    before = _snapshot(tmp_path)
    with pytest.raises(error) as caught:
        ReplayBackend(path)
    message = _one_line(str(caught.value))
    assert str(path.name) in message and named in message, message
    assert _snapshot(tmp_path) == before
