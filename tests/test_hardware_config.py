"""Hardware configuration, the documented cell.yaml, camera backends and import hygiene."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest
from pydrake.common.schema import Rotation, Transform
from pydrake.math import RollPitchYaw

from hardprobe.hardware import camera as camera_module
from hardprobe.hardware.camera import ReplayBackend, X_WC_of, open_camera
from hardprobe.hardware.config import (
    CameraHardwareConfig,
    ConfigError,
    HardwareConfig,
    LoadCellHardwareConfig,
    RobotConfig,
    load_hardware_config,
)

HARDWARE = Path(camera_module.__file__).parent


def _leaf_fields(cls, prefix=""):
    for f in dataclasses.fields(cls):
        if dataclasses.is_dataclass(f.type) or isinstance(f.default_factory, type):
            yield from _leaf_fields(f.default_factory, prefix + f.name + ".")
        else:
            yield prefix + f.name


def test_the_template_cell_yaml_documents_every_field_and_cannot_run_as_it_is(tmp_path):
    template = HARDWARE / "cell.yaml"
    with pytest.raises(ConfigError, match=r"cell.yaml: hardware.robot.ip is required"):
        load_hardware_config(template)
    text = template.read_text()
    blanks = [ln.split(":")[0].strip() for ln in text.splitlines() if ln.rstrip().endswith(":")]
    assert {"ip", "port", "X_WC"} <= set(blanks)
    filled = (
        text.replace("    ip:\n", "    ip: 10.0.0.7\n")
        .replace("    port:\n", "    port: /dev/ttyUSB3\n")
        .replace(
            "    X_WC:\n",
            "    X_WC: {translation: [0.5, 0, 0.45], rotation: !Rpy {deg: [0, 0, 0]}}\n",
        )
    )
    (tmp_path / "cell.yaml").write_text(filled)
    config = load_hardware_config(tmp_path / "cell.yaml")  # the three blanks were all it lacked
    assert config.robot.ip == "10.0.0.7" and config.load_cell.port == "/dev/ttyUSB3"
    assert config.robot.tcp == [0.07, 0.0, 0.08, 0.0, 0.0, 0.0]
    assert config.robot.payload_mass == pytest.approx(0.08)
    lines = text.splitlines()
    for name in _leaf_fields(HardwareConfig):
        key = name.rsplit(".", 1)[-1] + ":"
        where = [i for i, ln in enumerate(lines) if ln.strip().startswith(key)]
        assert where, f"cell.yaml lacks {name}"
        # a comment heads the group of at most 3 keys this key belongs to
        above = [ln.strip() for ln in lines[max(0, where[0] - 3) : where[0]]]
        assert any(ln.startswith("#") for ln in above), f"cell.yaml does not document {name}"


def test_no_safety_relevant_setting_has_a_default():
    """A missing one is a one-line error naming it, never a guess (issue 15)."""
    empty = HardwareConfig()  # a sim scenario's section: allowed, but no cell
    with pytest.raises(ConfigError, match=r"^hardware.robot.ip is required"):
        empty.validate(complete=True)
    for section in (RobotConfig, LoadCellHardwareConfig):
        for name in section.REQUIRED:
            assert getattr(section(), name) is None, f"{section.__name__}.{name} has a default"
    modbus = LoadCellHardwareConfig(protocol="modbus")
    assert {"slave_address", "register", "modbus_function"} <= set(modbus.required())
    assert CameraHardwareConfig().X_WC is None


def test_bad_values_are_value_errors_with_the_field_name():
    with pytest.raises(ValueError, match="load_cell.protocol"):
        load_hardware_config(data="hardware: {load_cell: {protocol: usb}}")
    with pytest.raises(ValueError, match="max_joint_speed"):
        RobotConfig(max_joint_speed=4.0)
    with pytest.raises(ValueError, match="sign"):
        LoadCellHardwareConfig(sign=2.0)
    with pytest.raises(ValueError, match="camera.backend"):
        CameraHardwareConfig(backend="kinect")
    with pytest.raises(ValueError, match="cell_priority"):
        HardwareConfig(cell_priority=100)


def test_replay_reads_ply_and_pcd_and_the_extrinsics_move_it_to_world(tmp_path):
    pts = np.array([[0.1, 0.2, 0.6], [-0.1, 0.0, 0.5], [0.0, 0.05, 0.55]])
    pcd = o3d.geometry.PointCloud()
    pcd.points = o3d.utility.Vector3dVector(pts)
    for suffix in (".ply", ".pcd"):
        path = tmp_path / f"cap{suffix}"
        o3d.io.write_point_cloud(str(path), pcd)
        cap = open_camera(CameraHardwareConfig(backend="replay", file=str(path))).capture()
        np.testing.assert_allclose(cap.points_C, pts, atol=1e-6)
        assert cap.depth_m.shape == (0, 0)
    pose = Transform(translation=[1.0, 2.0, 3.0], rotation=Rotation(RollPitchYaw(0, 0, np.pi / 2)))
    X_WC = X_WC_of(CameraHardwareConfig(X_WC=pose))
    np.testing.assert_allclose(X_WC.multiply([1.0, 0.0, 0.0]), [1.0, 3.0, 3.0], atol=1e-12)


def test_replay_errors_are_clear(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        ReplayBackend(tmp_path / "missing.ply")
    with pytest.raises(ValueError, match=".ply or .pcd"):
        ReplayBackend(tmp_path / "cloud.xyz")
    with pytest.raises(ValueError, match="needs camera.file"):
        open_camera(CameraHardwareConfig(backend="replay", file=""))


@pytest.mark.parametrize(("backend", "module"), [("realsense", "pyrealsense2"),
                                                  ("percipio", "pcammls")])  # fmt: skip
def test_missing_camera_sdks_give_an_install_hint(backend, module):
    code = (
        f"import sys; sys.modules[{module!r}] = None\n"
        "from hardprobe.hardware.camera import open_camera\n"
        "from hardprobe.hardware.config import CameraHardwareConfig\n"
        f"try:\n    open_camera(CameraHardwareConfig(backend={backend!r}))\n"
        "except ImportError as e:\n    print(e)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert f"camera backend '{backend}' needs" in out.stdout, out.stderr


def test_the_hardware_path_never_imports_the_simulation_station():
    code = (
        "import sys\n"
        "import hardprobe.hardware.station\n"
        "bad = [m for m in sys.modules if m.startswith('hardprobe.station')]\n"
        "print(bad)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr
    for source in HARDWARE.glob("*.py"):
        text = source.read_text()
        for name in ("contact_results", "body_poses", "query_object", "MultibodyPlant"):
            assert name not in text, f"{source.name} mentions the sim-only {name}"


def test_the_cells_protocol_section_slows_the_shared_protocol_on_the_hardware_driver(tmp_path):
    """cell.yaml's ``protocol:`` keeps the speeds not verified on the arm slower; the session
    on the hardware driver runs them over its own protocol, the sim runs the shared one."""
    from hardprobe.probing.protocol import ProbeProtocol
    from hardprobe.station.scenario import load_scenario
    from hardprobe.station.session import cell_protocol

    fields = {f.name for f in dataclasses.fields(ProbeProtocol)}
    overrides = load_scenario(HARDWARE / "cell.yaml").hardware.protocol.overrides()
    assert overrides and set(overrides) <= fields
    shared = ProbeProtocol(press_depth_mm=3.2)
    cell = load_scenario(HARDWARE / "cell.yaml")
    ran = cell_protocol(cell, shared)
    for name, value in overrides.items():
        assert getattr(ran, name) == value, name
        # slower: a lower speed or acceleration, a longer slow zone or wait before the tare
        longer = name in {"approach_min_mm", "tare_settle_s"}
        assert value >= getattr(shared, name) if longer else value <= getattr(shared, name)
    assert ran.press_depth_mm == 3.2  # what the cell does not set stays the session's
    assert cell_protocol(load_scenario(), shared) is shared
    with pytest.raises(ConfigError, match=r"hardware.protocol.joint_accel_rad_s2 must be > 0"):
        load_hardware_config(data="hardware: {protocol: {joint_accel_rad_s2: -1.0}}")
    with pytest.raises(ConfigError, match=r"hardware.protocol.jerk is not a setting"):
        load_hardware_config(data="hardware: {protocol: {jerk: 1.0}}")
