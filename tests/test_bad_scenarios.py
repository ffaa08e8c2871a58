"""Scenario files are checked as such: YAML that does not parse, an unknown key, a wrong type, a
field of the older format (camera position/target, 6-number radian poses) is one line naming the
file and the key, exit code 2, before anything is built or written."""

from __future__ import annotations

import pytest

from hardprobe.cli import main
from hardprobe.cli.exit_codes import EXIT_USAGE
from hardprobe.station.scenario import ScenarioError, load_scenario
from hardprobe.station.spec import load_spec

#: name -> (scenario file text, what the one-line error must contain besides the file name).
BAD_FILES = {
    "not YAML": ("camera: {width: 640\n", ":2:1: not valid YAML"),
    "a list, not a mapping": ("- driver: sim\n", "must be a mapping"),
    "unknown key": ("camera:\n  widht: 640\n", "camera.widht is not a setting"),
    "unknown section": ("cameras: {}\n", "cameras is not a setting"),
    "wrong type": ("depth_noise: {seed: 1.5}\n", "depth_noise.seed must be a whole number"),
    "text for a number": ("camera: {z_far: far}\n", "camera.z_far must be a finite number"),
    "unknown tag": ("camera: {focal: !Fov {y: 45}}\n", "camera.focal: !Fov is not one of"),
    "two angles": (
        "arm: {X_WB: {rotation: !Rpy {deg: [0, 90]}}}\n",
        "arm.X_WB.rotation.deg needs 3 numbers",
    ),
    "old camera position": (
        "camera: {position: [0.5, 0, 0.45], target: [0, 0, 0.02]}\n",
        "camera.position is from an older format: the camera's pose is camera.X_PB",
    ),
    "old camera noise": ("camera: {noise: {seed: 3}}\n", "camera.noise is from an older format"),
    "old radian base pose": (
        "arm: {base_pose: [-0.4, 0, 0, 0, 0, 3.14159]}\n",
        "arm.base_pose is from an older format: the arm's base pose is arm.X_WB",
    ),
    "old radian object pose": (
        "object: {pose: [0, 0, 0, 0, 0, 0.3]}\n",
        "object.pose is a pose {translation: [x, y, z], rotation: !Rpy {deg:",
    ),
    "pose in another frame": (
        "camera: {X_PB: {base_frame: tool0}}\n",
        "camera.X_PB.base_frame must be world",
    ),
    "depth range": ("camera: {z_near: 2.5, z_far: 2.0}\n", "0 < z_near < z_far"),
    "bad driver": ("driver: robot\n", "driver must be 'sim' or 'hardware'"),
    "hardware key": ("driver: hardware\nhardware: {robot: {ipp: 1}}\n", "hardware.robot.ipp"),
    "old radian camera extrinsics": (
        "driver: hardware\nhardware: {camera: {X_WC: [0.5, 0, 0.45, 0, 0, 0]}}\n",
        "hardware.camera.X_WC is a pose {translation",
    ),
}


@pytest.mark.parametrize("case", BAD_FILES)
def test_a_bad_scenario_file_is_one_line_naming_file_and_key(case, tmp_path):
    text, expected = BAD_FILES[case]
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ValueError) as error:
        load_scenario(path)
    message = str(error.value)
    assert "\n" not in message and message.startswith(str(path)), message
    assert expected in message, message


@pytest.mark.parametrize("case", ["unknown key", "old camera position", "old radian base pose"])
def test_bad_scenario_text_names_the_option(case):
    text, expected = BAD_FILES[case]
    with pytest.raises(ScenarioError, match="^--scenario-text: ") as error:
        load_scenario(scenario_text=text)
    assert expected in str(error.value)


@pytest.mark.parametrize("case", ["not YAML", "unknown key", "old camera position"])
def test_simulate_refuses_a_bad_scenario_before_building_anything(case, tmp_path, capsys):
    text, expected = BAD_FILES[case]
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    out = tmp_path / "session"
    code = main(["simulate", "--scenario", str(path), "--out", str(out), "--no-progress"])
    assert code == EXIT_USAGE
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0] and expected in err[0], err
    assert not out.exists()


def test_a_missing_scenario_file_is_a_usage_error(tmp_path, capsys):
    code = main(["cell", "--scenario", str(tmp_path / "none.yaml")])
    assert code == EXIT_USAGE
    assert "none.yaml does not exist" in capsys.readouterr().err


def test_an_old_spec_with_a_radian_object_pose_is_refused_naming_the_field(tmp_path):
    path = tmp_path / "spec.yaml"
    path.write_text("object: raw_steak\nobject_pose: [0.02, 0, 0, 0, 0, 0.3]\n")
    with pytest.raises(ValueError, match=r"spec.yaml: object_pose is a pose \{translation"):
        load_spec(path)


def test_the_shipped_templates_load():
    scenario = load_scenario()
    assert scenario.camera.width == 640 and scenario.driver == "sim"
    assert scenario.camera_position() == pytest.approx((0.5, 0.0, 0.45))
    # The camera looks at (0, 0, 0.02) m: its optical axis passes within 1e-6 m of it.
    X_WC = scenario.X_WC()
    to_target = [0.0, 0.0, 0.02] - X_WC.translation()
    axis = X_WC.rotation().col(2)
    assert abs(to_target @ axis) == pytest.approx(sum(to_target**2) ** 0.5, abs=1e-6)
