"""Bad input through the command line (issue 15): options, object files, scenario and spec
files, session folders given to ``--resume`` and ``compare``, and ``cell``'s options.

A table of cases, each an argument list run through ``hardprobe.cli.main`` in one fresh
interpreter (so ``pydrake`` starts unloaded). Each case asserts exit code 2, one message line
on stderr naming the option or file and the value, no traceback, nothing written or changed
anywhere under the test's folder, and that pydrake was still not imported when the command
refused. A few controls check the checks refuse nothing good (the catalogue's SDFs, a valid
spec, a resumable folder).
"""

from __future__ import annotations

import dataclasses as dc
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import block_sdf

from hardprobe.catalogue import CATALOGUE
from hardprobe.cli import build_parser
from hardprobe.cli.validation import (
    SESSION_KEYS,
    SPEC_DEFAULTS,
    SPEC_KEYS,
    UsageError,
    check_model_file,
    check_session_args,
)
from hardprobe.perception import ObjectCloud
from hardprobe.session_files import read_t0, seal_text, write_t0

GOOD_SDF = block_sdf((0.06, 0.06, 0.04), 200e3, "good_block")


COLLISION = GOOD_SDF[GOOD_SDF.index("      <collision") : GOOD_SDF.index("    </link>")]
MODULUS = "<drake:hydroelastic_modulus>200000.0</drake:hydroelastic_modulus>"
SPEC = """object: raw_steak
object_pose: null
scenario: null
scenario_text: ''
session:
  num1: 2
  num2: 3
  strategy: paper
  seed: 0
"""

#: Files the cases refer to, relative to the test folder (text, or bytes).
FILES: dict[str, str | bytes] = {
    "a_file": "not a folder\n",
    "good.sdf": GOOD_SDF,
    "page.xml": "<html><body>not a model</body></html>\n",
    "broken.sdf": GOOD_SDF.replace("</link>", "</lnk>"),
    "empty.sdf": "",
    "garbage.sdf": bytes(range(256)),
    "latin1.sdf": GOOD_SDF.replace("good_block", "bl\xf6ck").encode("latin-1"),
    "no_model.sdf": '<?xml version="1.0"?>\n<sdf version="1.9">\n</sdf>\n',
    "two_models.sdf": GOOD_SDF.replace("</sdf>", GOOD_SDF.split('<sdf version="1.9">')[1]),
    "two_links.sdf": GOOD_SDF.replace("    </link>", '    </link>\n    <link name="b2"/>'),
    "rigid.sdf": GOOD_SDF.replace(COLLISION, ""),
    "not_compliant.sdf": GOOD_SDF.replace("<drake:compliant_hydroelastic/>", ""),
    "modulus_text.sdf": GOOD_SDF.replace(MODULUS, MODULUS.replace("200000.0", "soft")),
    "modulus_negative.sdf": GOOD_SDF.replace(MODULUS, MODULUS.replace("200000.0", "-5")),
    "modulus_empty.sdf": GOOD_SDF.replace(MODULUS, MODULUS.replace("200000.0", "")),
    "modulus_nan.sdf": GOOD_SDF.replace(MODULUS, MODULUS.replace("200000.0", "nan")),
    "notes.txt": "a steak, probably\n",
    "zero.urdf": '<robot name="r"><link name="l"><collision><drake:proximity_properties>'
    '<drake:compliant_hydroelastic/><drake:hydroelastic_modulus value="0"/>'
    "</drake:proximity_properties></collision></link></robot>\n",
    "scenario_bad.yaml": "camera: {noise: {seed: 3}\nobject: x\n",
    "scenario_list.yaml": "- driver\n- sim\n",
    "scenario_empty.yaml": "",
    "scenario_tabs.yaml": "camera:\n\tposition: [0, 0, 1]\n",
    "scenario_binary.yaml": b"\xff\xfe\x00garbage",
    "spec_bad.yaml": "session: {num1: 2\n",
    "spec_unknown.yaml": SPEC + "colour: red\n",
    "spec_num1_text.yaml": SPEC.replace("num1: 2", "num1: ten"),
    "spec_num1_huge.yaml": SPEC.replace("num1: 2", "num1: 1000000000"),
    "spec_strategy.yaml": SPEC.replace("strategy: paper", "strategy: best"),
    "spec_seed.yaml": SPEC.replace("seed: 0", "seed: -3"),
    "spec_protocol.yaml": SPEC + "  protocol: {press_depth_mm: -1.0}\n",
    "spec_protocol_key.yaml": SPEC + "  protocol: {press_depth: 4.0}\n",
    "spec_protocol_steps.yaml": SPEC + "  protocol: {press_depth_mm: 4.1}\n",
    "spec_pose.yaml": SPEC.replace("object_pose: null", "object_pose: [0, 0, 0, 0, 0]"),
    "spec_session_list.yaml": "session: [1, 2]\n",
    "spec_max_time.yaml": SPEC + "  max_time_per_probe: 0\n",
    "spec_feature_radius.yaml": SPEC + "  feature_radius: -0.01\n",
    "spec_noise_max.yaml": SPEC + "  hardness_noise_max: .nan\n",
    "spec_object.yaml": SPEC.replace("object: raw_steak", "object: 5"),
    "spec_scenario_text.yaml": SPEC.replace("scenario_text: ''", "scenario_text: '{a: '"),
    "spec_session_key.yaml": SPEC + "  num3: 4\n",
    "spec_a_list.yaml": "- 1\n",
    # session folders
    "session/session.yaml": seal_text(SPEC),
    "session/probes.jsonl": "",
    "taken/probes.jsonl": "",
    "taken_spec/session.yaml": seal_text(SPEC),
    "no_spec/probes.jsonl": "",
    "old/session.json": "{}\n",
    "resume_bad_yaml/session.yaml": "object: [raw\n",
    "resume_edited/session.yaml": seal_text(SPEC).replace("raw_steak", "cooked_steak"),
    "resume_list/session.yaml": "- 1\n- 2\n",
    "resume_unknown/session.yaml": SPEC + "colour: red\n",
    "resume_negative/session.yaml": SPEC.replace("num1: 2", "num1: -2"),
    "resume_binary/session.yaml": b"\xfe\xfe\xfe",
    "resume_log_dir/session.yaml": seal_text(SPEC),
    "resume_log_dir/probes.jsonl/x": "",
    "resume_spec_dir/session.yaml/x": "",
    "compare_log_dir/probes.jsonl/x": "",
    "resume_t0_garbage/session.yaml": seal_text(SPEC),
    "resume_t0_garbage/t0.npz": b"PK\x03\x04 not a zip",
    "resume_t0_keys/session.yaml": seal_text(SPEC),
    "resume_t0_nan/session.yaml": seal_text(SPEC),
    "resume_t0_dir/session.yaml": seal_text(SPEC),
    "resume_t0_dir/t0.npz/x": "",
    "compare_no_log/summary.json": "{}\n",
    "compare_summary_bad/probes.jsonl": "",
    "compare_summary_bad/summary.json": "{object: raw}\n",
    "compare_summary_list/probes.jsonl": "",
    "compare_summary_list/summary.json": "[1, 2]\n",
}


def _cases() -> dict[str, tuple[list[str], str]]:
    """name -> (arguments, what the message must contain); paths relative to the folder."""
    sim = ["simulate", "--no-progress"]
    run = ["run", "--no-progress"]
    cell_yaml = str(Path(__file__).resolve().parents[1] / "hardware" / "cell.yaml")
    return {
        # --out
        "--out an existing file": ([*sim, "--out", "a_file"], "--out a_file is a file"),
        "--out under a file": ([*sim, "--out", "a_file/x"], "a_file is a file, so"),
        "--out deep under a file": ([*sim, "--out", "a_file/x/y"], "a_file is a file, so"),
        "--out holding a session": ([*sim, "--out", "taken"], "--out taken already holds"),
        "--out holding a spec": ([*sim, "--out", "taken_spec"], "taken_spec already holds"),
        # counts, seed
        "--seed -1": ([*sim, "--seed", "-1"], "--seed must be in [0, 4294967295], got -1"),
        "--seed 2**32": ([*sim, "--seed", str(2**32)], "--seed must be in"),
        "--num1 1e9": ([*sim, "--num1", "1000000000"], "--num1 must be in [0, 1000]"),
        "--num2 5000": ([*sim, "--num2", "5000"], "--num2 must be in [0, 1000], got 5000"),
        "no probes": ([*sim, "--num1", "0", "--num2", "0"], "must be at least 1"),
        # --object-pose
        "pose nan": ([*sim, "--object-pose", "nan", "0", "0", "0", "0", "0"], "--object-pose"),
        "pose inf": ([*sim, "--object-pose", "0", "inf", "0", "0", "0", "0"], "got inf"),
        "pose 1e400": ([*sim, "--object-pose", "0", "0", "1e400", "0", "0", "0"], "got inf"),
        # --object
        "object a folder": ([*sim, "--object", "session"], "--object session is a folder"),
        "object missing sdf": ([*sim, "--object", "missing.sdf"], "missing.sdf does not exist"),
        "object unknown name": ([*sim, "--object", "steak"], "unknown object 'steak'"),
        "object empty": ([*sim, "--object", ""], "--object is empty"),
        "object blank": ([*sim, "--object", "  "], "--object is empty"),
        "object not SDF XML": ([*sim, "--object", "page.xml"], "root element is <html>"),
        "object bad XML": ([*sim, "--object", "broken.sdf"], "broken.sdf:18:7: not well-formed"),
        "object empty file": ([*sim, "--object", "empty.sdf"], "not well-formed XML"),
        "object binary": ([*sim, "--object", "garbage.sdf"], "not UTF-8"),
        "object latin-1": ([*sim, "--object", "latin1.sdf"], "latin1.sdf is not UTF-8"),
        "object no model": ([*sim, "--object", "no_model.sdf"], "found 0"),
        "object two models": ([*sim, "--object", "two_models.sdf"], "one <model>, found 2"),
        "object two links": ([*sim, "--object", "two_links.sdf"], "one <link>, found 2"),
        "object rigid": ([*sim, "--object", "rigid.sdf"], "no compliant-hydroelastic"),
        "object not compliant": ([*sim, "--object", "not_compliant.sdf"], "no compliant"),
        "modulus text": ([*sim, "--object", "modulus_text.sdf"], "got 'soft'"),
        "modulus negative": ([*sim, "--object", "modulus_negative.sdf"], "got '-5'"),
        "modulus empty": ([*sim, "--object", "modulus_empty.sdf"], "got ''"),
        "modulus nan": ([*sim, "--object", "modulus_nan.sdf"], "got 'nan'"),
        "object a text file": ([*sim, "--object", "notes.txt"], "notes.txt:1:1: not well"),
        "urdf modulus zero": ([*sim, "--object", "zero.urdf"], "got '0'"),
        # --scenario, --scenario-text (the file's YAML, not its schema)
        "scenario missing": ([*sim, "--scenario", "nope.yaml"], "nope.yaml does not exist"),
        "scenario a folder": ([*sim, "--scenario", "session"], "session is a folder"),
        "scenario bad YAML": ([*sim, "--scenario", "scenario_bad.yaml"], "bad.yaml:2:1: not valid"),
        "scenario a list": ([*sim, "--scenario", "scenario_list.yaml"], "holds a list"),
        "scenario empty": ([*sim, "--scenario", "scenario_empty.yaml"], "holds nothing"),
        "scenario tabs": ([*sim, "--scenario", "scenario_tabs.yaml"], "not valid YAML"),
        "scenario binary": ([*sim, "--scenario", "scenario_binary.yaml"], "not UTF-8"),
        "scenario-text bad": ([*sim, "--scenario-text", "{camera: "], "--scenario-text:"),
        "scenario-text a word": ([*sim, "--scenario-text", "fast"], "got 'fast'"),
        # --spec
        "spec missing": ([*sim, "--spec", "nope.yaml"], "--spec nope.yaml does not exist"),
        "spec bad YAML": ([*sim, "--spec", "spec_bad.yaml"], "spec_bad.yaml:2"),
        "spec a list": ([*sim, "--spec", "spec_a_list.yaml"], "holds a list"),
        "spec unknown key": ([*sim, "--spec", "spec_unknown.yaml"], "colour is not a setting"),
        "spec num1 text": ([*sim, "--spec", "spec_num1_text.yaml"], "num1 must be a whole"),
        "spec num1 huge": ([*sim, "--spec", "spec_num1_huge.yaml"], "session.num1 must be in"),
        "spec strategy": ([*sim, "--spec", "spec_strategy.yaml"], "got 'best'"),
        "spec seed": ([*sim, "--spec", "spec_seed.yaml"], "session.seed must be in"),
        "spec protocol": ([*sim, "--spec", "spec_protocol.yaml"], "press_depth_mm must be"),
        "spec protocol key": ([*sim, "--spec", "spec_protocol_key.yaml"], "press_depth is not"),
        "spec protocol steps": ([*sim, "--spec", "spec_protocol_steps.yaml"], "whole number"),
        "spec pose as a list": ([*sim, "--spec", "spec_pose.yaml"], "object_pose is a pose {"),
        "spec session list": ([*sim, "--spec", "spec_session_list.yaml"], "session must be"),
        "spec max time 0": ([*sim, "--spec", "spec_max_time.yaml"], "max_time_per_probe"),
        "spec feature radius < 0": (
            [*sim, "--spec", "spec_feature_radius.yaml"],
            "session.feature_radius must be a finite number > 0",
        ),
        "spec noise max NaN": (
            [*sim, "--spec", "spec_noise_max.yaml"],
            "session.hardness_noise_max must be a finite number > 0",
        ),
        "spec object 5": ([*sim, "--spec", "spec_object.yaml"], "object must be a name"),
        "spec scenario_text": ([*sim, "--spec", "spec_scenario_text.yaml"], "scenario_text"),
        "spec session key": ([*sim, "--spec", "spec_session_key.yaml"], "session.num3 is not"),
        # --resume
        "resume missing": ([*sim, "--resume", "gone"], "--resume gone does not exist"),
        "resume a file": ([*sim, "--resume", "a_file"], "a_file is a file"),
        "resume no spec": ([*sim, "--resume", "no_spec"], "no_spec is not a session folder"),
        "resume old folder": ([*sim, "--resume", "old"], "older hardprobe (session.json"),
        "resume bad YAML": ([*sim, "--resume", "resume_bad_yaml"], "session.yaml:2"),
        "resume edited spec": ([*sim, "--resume", "resume_edited"], "changed after the session"),
        "resume spec a list": ([*sim, "--resume", "resume_list"], "holds a list"),
        "resume unknown key": ([*sim, "--resume", "resume_unknown"], "colour is not a setting"),
        "resume negative num1": ([*sim, "--resume", "resume_negative"], "got -2"),
        "resume binary spec": ([*sim, "--resume", "resume_binary"], "not UTF-8"),
        "resume log a folder": ([*sim, "--resume", "resume_log_dir"], "is not a file"),
        "resume spec a folder": ([*sim, "--resume", "resume_spec_dir"], "is a folder"),
        "resume t0 garbage": ([*sim, "--resume", "resume_t0_garbage"], "not a T0 file"),
        "resume t0 keys": ([*sim, "--resume", "resume_t0_keys"], "lacks normals, table_plane"),
        "resume t0 nan": ([*sim, "--resume", "resume_t0_nan"], "are not all finite"),
        "resume t0 a folder": ([*sim, "--resume", "resume_t0_dir"], "not a T0 file"),
        "resume --num1": ([*sim, "--resume", "session", "--num1", "9"], "--num1 9 conflicts"),
        "resume --seed": ([*sim, "--resume", "session", "--seed", "5"], "seed: 0"),
        "resume --strategy": (
            [*sim, "--resume", "session", "--strategy", "random"], "strategy: paper",
        ),
        "resume --object": (
            [*sim, "--resume", "session", "--object", "cooked_steak"], "object: raw_steak",
        ),
        "resume --object-pose": (
            [*sim, "--resume", "session", "--object-pose", "0", "0", "0", "0", "0", "1"],
            "--object-pose 0.0 0.0 0.0 0.0 0.0 1.0 conflicts",
        ),
        "resume --scenario-text": (
            [*sim, "--resume", "session", "--scenario-text", "{a: 1}"], "scenario_text: ",
        ),
        "resume --out": ([*sim, "--resume", "session", "--out", "x"], "--out x cannot be given"),
        "resume --spec": (
            [*sim, "--resume", "session", "--spec", "spec_bad.yaml"], "--spec spec_bad.yaml",
        ),
        # compare
        "compare missing": (["compare", "gone", "session"], "session folder gone does not"),
        "compare a file": (["compare", "session", "a_file"], "a_file is a file"),
        "compare no log": (["compare", "compare_no_log", "session"], "has no probes.jsonl"),
        "compare log a folder": (["compare", "session", "compare_log_dir"], "is not a file"),
        "compare summary not JSON": (
            ["compare", "session", "compare_summary_bad"], "summary.json: not valid JSON",
        ),
        "compare summary a list": (
            ["compare", "compare_summary_list", "session"], "not a session summary",
        ),
        "compare too few probes": (["compare", "session", "session"], "fewer than 3"),
        # cell
        "cell save-cloud no folder": (
            ["cell", "--save-cloud", "nowhere/t0.ply"], "the folder nowhere does not exist",
        ),
        "cell save-cloud suffix": (["cell", "--save-cloud", "t0.txt"], "must end in .ply"),
        "cell save-cloud a folder": (["cell", "--save-cloud", "session"], "must end in"),
        "cell save-cloud under a file": (
            ["cell", "--save-cloud", "a_file/t0.ply"], "a_file is a file, not a folder",
        ),
        "cell object missing": (["cell", "--object", "nope.sdf"], "nope.sdf does not exist"),
        "cell object bad XML": (["cell", "--object", "broken.sdf"], "not well-formed XML"),
        "cell scenario bad": (["cell", "--scenario", "scenario_bad.yaml"], "not valid YAML"),
        "cell scenario-text bad": (["cell", "--scenario-text", "[1, "], "--scenario-text"),
        # run (the real cell's command: refused before any connection)
        "run no scenario": ([*run, "--yes"], "run needs --scenario"),
        "run scenario missing": ([*run, "--scenario", "nope.yaml"], "nope.yaml does not exist"),
        "run scenario bad": ([*run, "--scenario", "scenario_bad.yaml"], "not valid YAML"),
        "run --seed -1": ([*run, "--scenario", cell_yaml, "--seed", "-1"], "--seed must be"),
        "run --num2 huge": ([*run, "--scenario", cell_yaml, "--num2", "99999"], "--num2 must"),
        "run --out a file": ([*run, "--scenario", cell_yaml, "--out", "a_file"], "is a file"),
        "run resume --seed": ([*run, "--resume", "session", "--seed", "4"], "--seed 4 conflicts"),
    }  # fmt: skip


#: argparse's own refusals: exit 2 with its usage lines, then one error line naming the option.
ARGPARSE_CASES: dict[str, tuple[list[str], str]] = {
    "--num1 -3": (["simulate", "--num1", "-3"], "argument --num1: must be >= 0, got -3"),
    "--num1 abc": (["simulate", "--num1", "abc"], "argument --num1: expected a whole number"),
    "--seed 1.5": (["simulate", "--seed", "1.5"], "argument --seed: invalid int value: '1.5'"),
    "--strategy best": (["simulate", "--strategy", "best"], "argument --strategy: invalid"),
    "pose of 3": (["simulate", "--object-pose", "1", "2", "3"], "argument --object-pose"),
    "pose a word": (["simulate", "--object-pose", *"abcdef"], "invalid float value: 'a'"),
}

#: Runs in the fresh interpreter: every case through main(), with what it did.
DRIVER = """
import contextlib, hashlib, io, json, sys, time
from pathlib import Path

def snapshot(root):
    return {str(p): (hashlib.sha1(p.read_bytes()).hexdigest() if p.is_file() else "dir")
            for p in sorted(root.rglob("*"))}

cases = json.loads(sys.argv[1])
root = Path.cwd()
t = time.perf_counter()
from hardprobe.cli import main
import_s = time.perf_counter() - t
results = {}
for name, argv in cases.items():
    before = snapshot(root)
    err = io.StringIO()
    t = time.perf_counter()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(argv)
        except SystemExit as e:
            code = e.code
    results[name] = {
        "code": code, "stderr": err.getvalue(), "seconds": time.perf_counter() - t,
        "pydrake": any(m == "pydrake" or m.startswith("pydrake.") for m in sys.modules),
        "changed": sorted(set(snapshot(root).items()) ^ set(before.items())),
    }
print(json.dumps({"import_s": import_s, "results": results}))
"""


def t0_cloud(points: np.ndarray) -> ObjectCloud:
    """A T0 of ``points`` (normals up) with zero counts."""
    normals = np.tile([0.0, 0.0, 1.0], (len(points), 1))
    counts = [f.name for f in dc.fields(ObjectCloud)][3:]
    return ObjectCloud(points, normals, np.array([0.0, 0.0, 1.0, 0.0]), **dict.fromkeys(counts, 0))


def _write_files(root: Path) -> None:
    for name, data in FILES.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(data, bytes):
            path.write_bytes(data)
        else:
            path.write_text(data)
    log = root / "session" / "probes.jsonl"  # two probes: too few to compare
    from test_bad_input import _result

    from hardprobe.session_files import ProbeLog

    for i in range(2):
        ProbeLog(log).append(_result(i))
    np.savez(root / "resume_t0_keys" / "t0.npz", points=np.zeros((3, 3)))
    write_t0(root / "resume_t0_nan" / "t0.npz", t0_cloud(np.full((4, 3), np.nan)))


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory) -> dict:
    root = tmp_path_factory.mktemp("cli_bad_input")
    _write_files(root)
    cases = {name: argv for name, (argv, _) in {**_cases(), **ARGPARSE_CASES}.items()}
    t = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-c", DRIVER, json.dumps(cases)],
        cwd=root,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    out["wall_s"] = time.perf_counter() - t
    return out


@pytest.mark.parametrize("case", list(_cases()))
def test_a_bad_command_line_is_refused_in_one_line_before_drake_loads(case, outcomes):
    named = _cases()[case][1]
    result = outcomes["results"][case]
    err = result["stderr"]
    assert result["code"] == 2, err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("hardprobe: error: "), err
    assert named in lines[0], lines[0]
    assert "Traceback" not in err
    assert result["changed"] == [], result["changed"]
    assert not result["pydrake"], f"pydrake was loaded before {case!r} was refused"


@pytest.mark.parametrize("case", list(ARGPARSE_CASES))
def test_argparse_refusals_end_in_one_line_naming_the_option(case, outcomes):
    named = ARGPARSE_CASES[case][1]
    result = outcomes["results"][case]
    assert result["code"] == 2
    last = result["stderr"].splitlines()[-1]
    assert "error: " in last and named in last, result["stderr"]
    assert result["changed"] == [] and not result["pydrake"]


def test_no_refusal_loaded_pydrake(outcomes):
    """Every refusal came before pydrake was imported; prints what they cost (-s shows it)."""
    seconds = [r["seconds"] for r in outcomes["results"].values()]
    print(
        f"\n{len(seconds)} refusals: import of hardprobe.cli {outcomes['import_s']:.2f} s, "
        f"per refusal median {sorted(seconds)[len(seconds) // 2] * 1e3:.1f} ms, "
        f"max {max(seconds) * 1e3:.1f} ms; the whole subprocess {outcomes['wall_s']:.1f} s"
    )
    assert not any(r["pydrake"] for r in outcomes["results"].values())


# --- controls: the checks refuse nothing good ---------------------------------------------------
def test_the_spec_key_lists_match_the_dataclasses():
    from hardprobe.station.session import SessionConfig
    from hardprobe.station.spec import SessionSpec

    assert tuple(f.name for f in dc.fields(SessionSpec)) == SPEC_KEYS
    assert tuple(f.name for f in dc.fields(SessionConfig)) == SESSION_KEYS
    spec = SessionSpec()
    for key, value in SPEC_DEFAULTS.items():
        node = spec
        for part in key.split("."):
            node = getattr(node, part)
        assert node == value, key


@pytest.mark.parametrize("name", list(CATALOGUE))
def test_every_catalogue_object_passes_the_model_check(name):
    check_model_file(CATALOGUE[name].path)


def test_good_options_pass_and_write_nothing(tmp_path):
    (tmp_path / "good.sdf").write_text(GOOD_SDF)
    (tmp_path / "spec.yaml").write_text(SPEC)
    argv = [
        "simulate", "--object", str(tmp_path / "good.sdf"), "--spec", str(tmp_path / "spec.yaml"),
        "--object-pose", "0.01", "0", "0", "0", "0", "0.3", "--seed", str(2**32 - 1),
        "--num1", "1000", "--scenario-text", "{camera: {noise: {seed: 3}}}",
        "--out", str(tmp_path / "new" / "deeper"),
    ]  # fmt: skip
    check_session_args(build_parser().parse_args(argv), "sim")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["good.sdf", "spec.yaml"]


def test_a_written_spec_resumes_and_an_edited_one_does_not(tmp_path):
    """The seal written by ``write_spec`` passes; one changed character is refused."""
    from hardprobe.station.spec import SessionSpec, write_spec

    write_spec(SessionSpec(), tmp_path)
    args = build_parser().parse_args(["simulate", "--resume", str(tmp_path), "--num1", "10"])
    check_session_args(args, "sim")  # a flag equal to the session's value is no conflict
    path = tmp_path / "session.yaml"
    path.write_text(path.read_text().replace("num2: 30", "num2: 31"))
    with pytest.raises(UsageError, match="changed after the session started"):
        check_session_args(args, "sim")


def test_a_message_names_the_file_line_of_bad_xml(tmp_path):
    path = tmp_path / "broken.sdf"
    path.write_text(FILES["broken.sdf"])
    with pytest.raises(UsageError) as caught:
        check_model_file(path)
    line = GOOD_SDF.splitlines().index("    </link>") + 1
    assert f"{path}:{line}:" in str(caught.value)


def test_the_cases_are_distinct_inputs():
    """No two cases are the same argument list (the count is of distinct inputs)."""
    argvs = [json.dumps(argv) for argv, _ in {**_cases(), **ARGPARSE_CASES}.values()]
    assert len(set(argvs)) == len(argvs)


def test_t0_round_trips_bit_for_bit(tmp_path):
    cloud = t0_cloud(np.random.default_rng(0).normal(size=(50, 3)))
    write_t0(tmp_path / "t0.npz", cloud)
    back = read_t0(tmp_path / "t0.npz")
    assert back.points.tobytes() == cloud.points.tobytes()
    assert back.normals.tobytes() == cloud.normals.tobytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t0.npz"]


@pytest.mark.slow
def test_an_object_refused_once_drake_loads_leaves_nothing_behind(tmp_path, capsys):
    """An object too big for the probing area passes the XML checks and is refused when the
    plant is built: one line, exit 2, and the session.yaml and folders it made are gone."""
    from hardprobe.cli import main

    (tmp_path / "big.sdf").write_text(block_sdf((0.5, 0.5, 0.04), 200e3, "big"))
    argv = ["simulate", "--object", str(tmp_path / "big.sdf"), "--no-progress"]
    assert main([*argv, "--out", str(tmp_path / "a" / "b")]) == 2
    errors = [e for e in capsys.readouterr().err.splitlines() if e.startswith("hardprobe: error")]
    assert len(errors) == 1 and "does not fit in the probing area" in errors[0], errors
    assert sorted(p.name for p in tmp_path.iterdir()) == ["big.sdf"]
