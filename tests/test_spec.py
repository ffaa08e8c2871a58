"""The session spec (session.yaml), scenario overrides and the one-place settings
(docs/design.md §§3, 11): written and read back, set from a file, refused when old."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hardprobe.cli import build_parser, main
from hardprobe.cli.session_command import session_spec
from hardprobe.probing.protocol import ProbeProtocol
from hardprobe.station.scenario import load_scenario, pose
from hardprobe.station.session import SessionConfig, planner_options, probe_controller_config
from hardprobe.station.spec import SPEC_FILE, SessionSpec, load_spec, read_spec, write_spec

CELL = Path(__file__).resolve().parents[1] / "hardware" / "cell.yaml"


def test_a_spec_round_trips_through_session_yaml(tmp_path):
    spec = SessionSpec(
        object="cooked_steak",
        object_pose=pose(0.01, 0.0, 0.0, yaw=12.0),
        scenario_text="{depth_noise: {seed: 3}}",
        session=SessionConfig(num1=3, num2=4, seed=7, protocol=ProbeProtocol(press_depth_mm=2.0)),
    )
    path = write_spec(spec, tmp_path)
    assert path.name == SPEC_FILE
    back = read_spec(tmp_path)
    assert back.object_pose.GetDeterministicValue().IsExactlyEqualTo(
        spec.object_pose.GetDeterministicValue()
    )
    back.object_pose = spec.object_pose
    assert back == spec


def test_a_spec_file_sets_the_protocol_and_the_command_line_overrides_it(tmp_path):
    (tmp_path / "mine.yaml").write_text(
        "session:\n  num1: 4\n  protocol: {press_depth_mm: 2.0, force_limit_n: 5.0}\n"
    )
    args = build_parser().parse_args(
        ["simulate", "--spec", str(tmp_path / "mine.yaml"), "--num2", "6", "--out", "x"]
    )
    spec, out = session_spec(args, "sim")
    assert (spec.session.num1, spec.session.num2) == (4, 6)
    assert spec.session.protocol.press_depth_mm == 2.0
    assert spec.session.protocol.force_limit_n == 5.0
    assert spec.session.protocol.press_step_mm == ProbeProtocol().press_step_mm
    assert out == Path("x")


def test_a_spec_file_sets_the_palpation_options_and_the_planner_gets_them(tmp_path):
    """``feature_radius`` and ``hardness_noise_max`` (issue 12 round 10) go from a spec file to
    session.yaml and to the planner; left out, they are None (the planner's defaults)."""
    (tmp_path / "palpate.yaml").write_text(
        "session:\n  feature_radius: 0.01\n  hardness_noise_max: 0.2\n"
    )
    args = build_parser().parse_args(
        ["simulate", "--spec", str(tmp_path / "palpate.yaml"), "--out", "x"]
    )
    spec, _ = session_spec(args, "sim")
    options = planner_options(spec.session)
    assert (options["feature_radius"], options["hardness_noise_max"]) == (0.01, 0.2)
    write_spec(spec, tmp_path)
    back = read_spec(tmp_path).session
    assert (back.feature_radius, back.hardness_noise_max) == (0.01, 0.2)
    default = planner_options(SessionConfig())
    assert (default["feature_radius"], default["hardness_noise_max"]) == (None, None)


def test_a_bad_spec_is_refused_with_the_key(tmp_path):
    (tmp_path / "bad.yaml").write_text("session:\n  protocol: {press_depth_mm: 1.0}\n")
    with pytest.raises(ValueError, match="press_depth_mm"):
        load_spec(tmp_path / "bad.yaml")  # 1.0 mm is not a whole number of 0.4 mm steps
    (tmp_path / "typo.yaml").write_text("session:\n  numm1: 3\n")
    with pytest.raises(ValueError, match=r"typo.yaml: session.numm1 is not a setting") as caught:
        load_spec(tmp_path / "typo.yaml")
    assert "\n" not in str(caught.value)


def test_an_old_session_folder_is_refused_with_a_message(tmp_path, capsys):
    (tmp_path / "session.json").write_text(json.dumps({"num1": 1}))
    assert main(["simulate", "--resume", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "older hardprobe" in err and "session.json" in err


def test_scenario_text_merges_over_the_file():
    scenario = load_scenario(
        scenario_text="{depth_noise: {seed: 3}, arm: {kp: [1, 2, 3, 4, 5, 6]}}"
    )
    assert scenario.depth_noise.seed == 3
    assert scenario.arm.kp == [1, 2, 3, 4, 5, 6]
    assert scenario.camera.width == load_scenario().camera.width
    with pytest.raises(ValueError, match="driver"):
        load_scenario(scenario_text="driver: robot")


def test_the_controller_steps_at_the_stations_command_period():
    # cell.yaml is a template with the camera extrinsics blank: fill them in as a user would.
    calibrated = "{hardware: {camera: {X_WC: {translation: [0.5, 0.1, 0.45]}}}}"
    sim, cell = load_scenario(), load_scenario(CELL, scenario_text=calibrated)
    assert probe_controller_config(sim).period == sim.arm.command_period == 0.002
    assert probe_controller_config(cell).period == cell.hardware.control_period == 0.008
    assert sim.camera_position() == pytest.approx((0.5, 0.0, 0.45))
    assert cell.camera_position() == (0.5, 0.1, 0.45)


def test_run_takes_the_same_session_options():
    args = build_parser().parse_args(
        ["run", "--scenario", str(CELL), "--object", "pad", "--num1", "1", "--seed", "4"]
    )
    spec, out = session_spec(args, "hardware")
    assert (spec.object, spec.session.num1, spec.session.seed, out) == ("pad", 1, 4, None)
    assert spec.scenario == str(CELL)
    with pytest.raises(ValueError, match="needs --scenario"):
        session_spec(build_parser().parse_args(["run"]), "hardware")
