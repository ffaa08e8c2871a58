"""Checks of everything a user types or hands in, before anything imports pydrake.

Each ``hardprobe`` command calls its check first (:func:`check_session_args`,
:func:`check_compare_args`, :func:`check_cell_args`): the options' values, the ``--out``
folder, the object (a catalogue name, or an SDF read as XML), the scenario and spec files (read
as YAML), and a ``--resume`` folder's ``session.yaml`` against the session spec (and its
``t0.npz``). A refusal is a
:class:`UsageError`: one line naming the option, file or key and the value, raised before
anything is written (the command exits 2). What needs Drake to check (an object's fit on the
table, the scenario's typed schema) is checked by the station, after this.

Drake-free: this module imports only the standard library, PyYAML and the core.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import warnings
import xml.parsers.expat
from dataclasses import fields
from pathlib import Path

from hardprobe.catalogue import CATALOGUE, DEFAULT_OBJECT, resolve_object
from hardprobe.planning.strategies import DEFAULT_STRATEGY, STRATEGIES
from hardprobe.probing.protocol import ProbeProtocol
from hardprobe.session_files import T0_NAME, check_sealed_text, read_t0
from hardprobe.yaml_check import SchemaError, Tagged, parse_yaml

#: Most probes a phase may ask for: the GP's cost grows as n^3, and 1000 probes are about
#: 1.5 h of robot time at the protocol's ~5 s per probe.
MAX_PROBES = 1000
#: Seeds are numpy's 32-bit range (what the planner's generator and the noise seeds take).
MAX_SEED = 2**32 - 1
#: The keys of a session spec (``hardprobe.station.spec.SessionSpec``) and of its ``session``
#: (``hardprobe.station.session.SessionConfig``); tests/test_cli_bad_input.py checks they
#: match the dataclasses.
SPEC_KEYS = (
    "object",
    "object_pose",
    "scenario",
    "scenario_text",
    "session",
    "versions",
    "effective_scenario",
)
SESSION_KEYS = (
    "num1",
    "num2",
    "strategy",
    "seed",
    "protocol",
    "max_time_per_probe",
    "lateral_min_height",
    "facet_tolerance",
    "feature_radius",
    "hardness_noise_max",
)
#: Options a resumed session takes from its ``session.yaml`` (argparse dest -> spec key).
RESUME_FIXED = {
    "spec": None,
    "object": "object",
    "object_name": "object",
    "object_pose": "object_pose",
    "scenario": "scenario",
    "scenario_text": "scenario_text",
    "num1": "session.num1",
    "num2": "session.num2",
    "strategy": "session.strategy",
    "seed": "session.seed",
    "out": None,
}
#: The values of the keys a spec file leaves out (SessionSpec's and SessionConfig's defaults;
#: the test of the key lists checks them).
SPEC_DEFAULTS = {
    "object": DEFAULT_OBJECT,
    "session.num1": 10,
    "session.num2": 30,
    "session.strategy": DEFAULT_STRATEGY,
    "session.seed": 0,
}
#: Options that may change from one segment of a session to the next.
RESUME_FREE = ("meshcat", "record", "no_progress", "yes")


class UsageError(ValueError):
    """Input the command refuses; the message is one line naming what is wrong."""


def show_warnings_as_lines() -> None:
    """Prints a :class:`ProbeLogWarning` (and any other warning) as one ``hardprobe: warning:``
    line on stderr, without the source line Python's default format adds."""

    def show(message, category, filename, lineno, file=None, line=None):
        text = " ".join(str(message).split())
        print(f"hardprobe: warning: {text}", file=file or sys.stderr)

    warnings.showwarning = show


# --- values ----------------------------------------------------------------------------------
def _whole(name: str, value, high: int) -> int:
    """A whole number in [0, high]."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise UsageError(f"{name} must be a whole number, got {value!r}")
    if not 0 <= value <= high:
        raise UsageError(f"{name} must be in [0, {high}], got {value}")
    return value


def check_count(name: str, value) -> int:
    """A probe count in [0, MAX_PROBES]."""
    return _whole(name, value, MAX_PROBES)


def check_seed(name: str, value) -> int:
    """A seed in [0, MAX_SEED]."""
    return _whole(name, value, MAX_SEED)


def check_strategy(name: str, value) -> str:
    if value not in STRATEGIES:
        raise UsageError(f"{name} must be one of {', '.join(STRATEGIES)}, got {value!r}")
    return value


def _finite(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def check_pose(name: str, value) -> list[float]:
    """Six finite numbers [x, y, z, roll, pitch, yaw] (m, degrees)."""
    if not isinstance(value, list | tuple) or len(value) != 6:
        raise UsageError(f"{name} needs 6 numbers [x, y, z, roll, pitch, yaw], got {value!r}")
    bad = [v for v in value if not _finite(v)]
    if bad:
        raise UsageError(f"{name} must be 6 finite numbers, got {bad[0]!r} in {list(value)}")
    return [float(v) for v in value]


def pose_of_tree(name: str, tree) -> list[float]:
    """[x, y, z, roll, pitch, yaw] (m, degrees) of a pose as a spec writes it:
    ``{translation: [x, y, z], rotation: !Rpy {deg: [roll, pitch, yaw]}}`` (rotation optional)."""
    shape = "{translation: [x, y, z], rotation: !Rpy {deg: [roll, pitch, yaw]}}"
    if isinstance(tree, list):
        raise UsageError(
            f"{name} is a pose {shape} (m, degrees), not a list of numbers (the older format)"
        )
    if not isinstance(tree, dict) or not set(tree) <= {"translation", "rotation"}:
        raise UsageError(f"{name} must be a pose {shape}, got {tree!r}")
    translation = tree.get("translation", [0.0, 0.0, 0.0])
    rotation = tree.get("rotation", Tagged("Rpy", {"deg": [0.0, 0.0, 0.0]}))
    if not (isinstance(rotation, Tagged) and rotation.tag == "Rpy"):
        raise UsageError(f"{name}.rotation must be !Rpy {{deg: [roll, pitch, yaw]}}")
    deg = rotation.value.get("deg") if isinstance(rotation.value, dict) else None
    if not isinstance(translation, list) or not isinstance(deg, list):
        raise UsageError(f"{name} must be a pose {shape}, got {tree!r}")
    return check_pose(name, [*translation, *deg])


def check_totals(name: str, num1: int, num2: int) -> None:
    if num1 + num2 == 0:
        raise UsageError(f"{name}: num1 plus num2 must be at least 1, got 0 and 0")


# --- files -----------------------------------------------------------------------------------
def _read_text(path: Path, what: str) -> str:
    """The UTF-8 text of the file ``path`` (``what`` names it in the message)."""
    if not path.exists():
        raise UsageError(f"{what} {path} does not exist")
    if path.is_dir():
        raise UsageError(f"{what} {path} is a folder, not a file")
    try:
        data = path.read_bytes()
    except OSError as error:
        raise UsageError(f"{what} {path} cannot be read: {error.strerror}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise UsageError(f"{what} {path} is not UTF-8 text (byte {error.start})") from None


def _yaml(text: str, where: str):
    """The YAML document ``text`` (``where``: the file or option, for the message)."""
    try:
        return parse_yaml(text, where)
    except SchemaError as error:
        raise UsageError(str(error)) from None


def check_yaml_mapping_file(path: str | Path, what: str) -> dict:
    """A YAML file holding a mapping (scenario, spec); the mapping."""
    path = Path(path).expanduser()
    tree = _yaml(_read_text(path, what), str(path))
    if not isinstance(tree, dict):
        raise UsageError(f"{what} {path} holds {_kind(tree)}, not a mapping of settings")
    return tree


def check_yaml_text(name: str, text: str) -> dict:
    """``--scenario-text``: YAML holding a mapping."""
    tree = _yaml(text, name)
    if not isinstance(tree, dict):
        raise UsageError(
            f"{name} must be a YAML mapping such as '{{camera: {{...}}}}', got {text!r}"
        )
    return tree


def _kind(value) -> str:
    return "nothing" if value is None else f"a {type(value).__name__}"


def check_object(name: str, value: str) -> None:
    """A catalogue name, or an SDF/URDF file that can be a probed object."""
    if not isinstance(value, str) or not value.strip():
        raise UsageError(f"{name} is empty")
    if value in CATALOGUE:
        return
    path = Path(value).expanduser()
    if path.is_dir():
        raise UsageError(f"{name} {path} is a folder; give an SDF file or a catalogue name")
    try:
        resolve_object(value)
    except ValueError as error:
        raise UsageError(f"{name}: {error}") from None
    check_model_file(path)


#: The root elements of the model formats the parser reads (SDFormat, URDF).
_MODEL_ROOTS = ("sdf", "robot")


def check_model_file(path: Path) -> None:
    """An object file read as XML: well formed, an ``<sdf>`` (or URDF ``<robot>``) root, one
    model of one link, and a compliant-hydroelastic collision with a positive modulus."""
    text = _read_text(path, "object file")
    parser = xml.parsers.expat.ParserCreate()  # no namespace processing: drake: is a prefix
    stack: list[str] = []
    seen = {"model": 0, "link": 0, "include": 0, "compliant": 0}
    modulus: list[tuple[int, str]] = []
    texts: list[str] = []
    root: list[str] = []
    attributes: list[dict] = []

    def start(tag, attrs):
        if not stack:
            root.append(tag)
        if not stack and tag not in _MODEL_ROOTS:
            raise UsageError(
                f"object file {path}:{parser.CurrentLineNumber}: the root element is <{tag}>, "
                "not <sdf> (an SDFormat file)"
            )
        if tag == "model" and stack == ["sdf"] or tag in ("link", "include"):
            seen[tag] += 1
        if tag == "drake:compliant_hydroelastic" and "collision" in stack:
            seen["compliant"] += 1
        stack.append(tag)
        attributes.append(attrs)
        texts.clear()

    def end(tag):
        attrs = attributes.pop()
        if tag == "drake:hydroelastic_modulus" and "collision" in stack:
            value = attrs.get("value", "".join(texts))  # URDF's attribute, SDFormat's text
            modulus.append((parser.CurrentLineNumber, value.strip()))
        stack.pop()

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.CharacterDataHandler = texts.append
    try:
        parser.Parse(text, True)
    except xml.parsers.expat.ExpatError as error:
        reason = xml.parsers.expat.ErrorString(error.code)
        raise UsageError(
            f"object file {path}:{error.lineno}:{error.offset + 1}: not well-formed XML ({reason})"
        ) from None
    if root == ["sdf"] and seen["model"] != 1:
        raise UsageError(f"object file {path}: expected one <model>, found {seen['model']}")
    if seen["include"]:
        return  # an included model's collisions are checked by the station's parser
    if seen["link"] != 1:
        raise UsageError(
            f"object file {path}: a probed object must be one <link>, found {seen['link']}"
        )
    for line, value in modulus:
        try:
            ok = float(value) > 0 and math.isfinite(float(value))
        except ValueError:
            ok = False
        if not ok:
            raise UsageError(
                f"object file {path}:{line}: drake:hydroelastic_modulus must be a positive "
                f"number (Pa), got {value!r}"
            )
    if not seen["compliant"] or not modulus:
        raise UsageError(
            f"object file {path}: has no compliant-hydroelastic collision geometry (add "
            "<drake:compliant_hydroelastic/> and <drake:hydroelastic_modulus> to a <collision>)"
        )


def check_new_folder(name: str, value: str | Path) -> Path:
    """A folder a command may create or fill: not a file, not under a file, writable, and not
    holding a session already."""
    path = Path(value).expanduser()
    if path.is_file():
        raise UsageError(f"{name} {path} is a file, not a folder")
    if path.is_dir() and any((path / f).exists() for f in ("probes.jsonl", "session.yaml")):
        raise UsageError(
            f"{name} {path} already holds a session; resume it with --resume {path} "
            "or give another --out"
        )
    existing = path
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise UsageError(f"{name} {path}: {existing} is a file, so {path} cannot be a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise UsageError(f"{name} {path}: cannot write in {existing} (permission denied)")
    return path


def check_output_file(name: str, value: str, suffixes: tuple[str, ...]) -> Path:
    """A file a command will write: a known suffix, its folder existing and writable."""
    path = Path(value).expanduser()
    if path.suffix.lower() not in suffixes:
        raise UsageError(f"{name} {path} must end in {' or '.join(suffixes)}")
    if path.is_dir():
        raise UsageError(f"{name} {path} is a folder, not a file")
    folder = path.parent
    if folder.exists() and not folder.is_dir():
        raise UsageError(f"{name} {path}: {folder} is a file, not a folder")
    if not folder.is_dir():
        raise UsageError(f"{name} {path}: the folder {folder} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise UsageError(f"{name} {path}: cannot write in {folder} (permission denied)")
    return path


# --- the session spec ------------------------------------------------------------------------
def _check_keys(tree: dict, allowed, where: str) -> None:
    for key in tree:
        if key not in allowed:
            raise UsageError(f"{where}{key} is not a setting (one of {', '.join(allowed)})")


def _number(where: str, value, low: float, strict: bool) -> None:
    if not _finite(value) or (value <= low if strict else value < low):
        bound = f"> {low}" if strict else f">= {low}"
        raise UsageError(f"{where} must be a finite number {bound}, got {value!r}")


def check_spec_tree(tree, where: str) -> None:
    """A session spec read as YAML (``where``: ``file:`` for the messages), before Drake's typed
    loader reads it: the keys of the spec, and each value's type and range."""
    if not isinstance(tree, dict):
        raise UsageError(f"{where} holds {_kind(tree)}, not a mapping of settings")
    _check_keys(tree, SPEC_KEYS, f"{where} ")
    obj = tree.get("object", DEFAULT_OBJECT)
    if not isinstance(obj, str) or not obj.strip():
        raise UsageError(f"{where} object must be a name or an SDF path, got {obj!r}")
    if tree.get("object_pose") is not None:
        pose_of_tree(f"{where} object_pose", tree["object_pose"])
    if tree.get("scenario") is not None and not isinstance(tree["scenario"], str):
        raise UsageError(f"{where} scenario must be a file name or null, got {tree['scenario']!r}")
    text = tree.get("scenario_text")
    if text is not None and not isinstance(text, str):
        raise UsageError(f"{where} scenario_text must be YAML text, got {text!r}")
    if text:
        check_yaml_text(f"{where} scenario_text", text)
    session = tree.get("session", {})
    if not isinstance(session, dict):
        raise UsageError(f"{where} session must be a mapping of settings, got {session!r}")
    _check_keys(session, SESSION_KEYS, f"{where} session.")
    for key in ("num1", "num2"):
        if key in session:
            check_count(f"{where} session.{key}", session[key])
    check_totals(f"{where} session", session.get("num1", 10), session.get("num2", 30))
    if "seed" in session:
        check_seed(f"{where} session.seed", session["seed"])
    if "strategy" in session:
        check_strategy(f"{where} session.strategy", session["strategy"])
    if "max_time_per_probe" in session:
        _number(f"{where} session.max_time_per_probe", session["max_time_per_probe"], 0, True)
    for key in ("lateral_min_height", "facet_tolerance"):
        if key in session:
            _number(f"{where} session.{key}", session[key], 0, False)
    for key in ("feature_radius", "hardness_noise_max"):
        if session.get(key) is not None:
            _number(f"{where} session.{key}", session[key], 0, True)
    protocol = session.get("protocol", {})
    if not isinstance(protocol, dict):
        raise UsageError(f"{where} session.protocol must be a mapping, got {protocol!r}")
    _check_keys(protocol, [f.name for f in fields(ProbeProtocol)], f"{where} session.protocol.")
    try:
        ProbeProtocol(**protocol).validate()
    except (TypeError, ValueError) as error:
        raise UsageError(f"{where} session.protocol: {error}") from None


def read_spec_tree(folder: Path) -> dict:
    """The ``session.yaml`` of a session folder, checked (its checksum, then the spec)."""
    path = folder / "session.yaml"
    if not path.exists():
        if (folder / "session.json").is_file():
            raise UsageError(
                f"--resume {folder} was written by an older hardprobe (session.json, no "
                "session.yaml) and cannot be resumed; start a new session"
            )
        raise UsageError(f"--resume {folder} is not a session folder: it has no session.yaml")
    text = _read_text(path, "session spec")
    try:
        check_sealed_text(text)
    except ValueError as error:
        raise UsageError(f"{path}: {error}") from None
    tree = _yaml(text, str(path))
    check_spec_tree(tree, f"{path}:")
    return tree


def _spec_value(tree: dict, key: str):
    node = tree
    for part in key.split("."):
        node = node.get(part) if isinstance(node, dict) else None
    return node


def _same(option: str, given, logged) -> bool:
    if option in ("object", "scenario") and isinstance(given, str) and isinstance(logged, str):
        return Path(given).expanduser().resolve() == Path(logged).expanduser().resolve()
    if option == "object_pose" and given is not None and logged is not None:
        return [float(v) for v in given] == pose_of_tree("session.yaml object_pose", logged)
    return given == logged


def check_resume(args: argparse.Namespace) -> dict:
    """A ``--resume DIR`` folder and the options given with it; returns its spec tree.

    An option that fixes what the session is (object, counts, seed, scenario...) is refused
    when its value differs from the session's; ``--out`` and ``--spec`` are refused outright.
    """
    folder = Path(args.resume).expanduser()
    if not folder.exists():
        raise UsageError(f"--resume {folder} does not exist")
    if not folder.is_dir():
        raise UsageError(f"--resume {folder} is a file, not a session folder")
    tree = read_spec_tree(folder)
    log = folder / "probes.jsonl"
    if log.exists() and not log.is_file():
        raise UsageError(f"--resume {folder}: {log} is not a file")
    if (folder / T0_NAME).exists():
        try:
            read_t0(folder / T0_NAME)
        except ValueError as error:
            raise UsageError(f"--resume {folder}: {error}") from None
    for option, key in RESUME_FIXED.items():
        given = getattr(args, option, None)
        if given is None:
            continue
        flag = "--" + option.replace("_", "-")
        if key is None:
            if option == "out" and Path(given).expanduser().resolve() == folder.resolve():
                continue
            raise UsageError(
                f"{flag} {given} cannot be given with --resume {folder}: a resumed session "
                "keeps its folder and its session.yaml"
            )
        logged = _spec_value(tree, key)
        if logged is None:
            logged = SPEC_DEFAULTS.get(key)
        if not _same(option, given, logged):
            shown = " ".join(map(str, given)) if isinstance(given, list) else given
            raise UsageError(
                f"{flag} {shown} conflicts with --resume {folder}, whose session.yaml has "
                f"{key.split('.')[-1]}: {logged}; a resumed session keeps its settings"
            )
    return tree


def resume_changes(args: argparse.Namespace) -> list[str]:
    """The options given with ``--resume`` that apply to this segment only."""
    return ["--" + o.replace("_", "-") for o in RESUME_FREE if getattr(args, o, False)]


# --- the commands ----------------------------------------------------------------------------
def check_session_args(args: argparse.Namespace, driver: str) -> None:
    """``simulate`` (``driver`` ``sim``) and ``run`` (``hardware``): every option and file."""
    if args.resume:
        check_resume(args)
        return
    for key in ("num1", "num2"):
        if getattr(args, key) is not None:
            check_count(f"--{key}", getattr(args, key))
    if args.seed is not None:
        check_seed("--seed", args.seed)
    if args.strategy is not None:
        check_strategy("--strategy", args.strategy)
    spec = {}
    if args.spec is not None:
        spec = check_yaml_mapping_file(args.spec, "--spec")
        check_spec_tree(spec, f"{Path(args.spec).expanduser()}:")
    session = spec.get("session", {})
    num1 = args.num1 if args.num1 is not None else session.get("num1", 10)
    num2 = args.num2 if args.num2 is not None else session.get("num2", 30)
    check_totals("--num1 and --num2", num1, num2)
    obj = getattr(args, "object", None)
    if obj is None:
        obj = getattr(args, "object_name", None)
    if driver == "sim":
        check_object("--object", obj if obj is not None else spec.get("object", DEFAULT_OBJECT))
        if args.object_pose is not None:
            check_pose("--object-pose", list(args.object_pose))
    elif obj is not None and not obj.strip():
        raise UsageError("--object is empty")
    scenario = args.scenario if args.scenario is not None else spec.get("scenario")
    if scenario is not None:
        check_yaml_mapping_file(scenario, "--scenario" if args.scenario else "scenario")
    elif driver == "hardware":
        raise UsageError(
            "run needs --scenario CELL.yaml: write the template with "
            "`hardprobe scenario --write cell.yaml`, then fill in the cell's values"
        )
    if args.scenario_text is not None:
        check_yaml_text("--scenario-text", args.scenario_text)
    if args.out is not None:
        check_new_folder("--out", args.out)


def check_compare_args(args: argparse.Namespace) -> None:
    """``compare A B``: two session folders with a readable probe log."""
    for name in ("dir_a", "dir_b"):
        folder = Path(getattr(args, name)).expanduser()
        if not folder.exists():
            raise UsageError(f"session folder {folder} does not exist")
        if not folder.is_dir():
            raise UsageError(f"session folder {folder} is a file, not a folder")
        log = folder / "probes.jsonl"
        if not log.exists():
            raise UsageError(f"session folder {folder} has no probes.jsonl: not a session folder")
        if not log.is_file():
            raise UsageError(f"session folder {folder}: {log} is not a file")
        summary = folder / "summary.json"
        if summary.exists():
            try:
                tree = json.loads(_read_text(summary, "summary"))
            except ValueError as error:
                raise UsageError(f"{summary}: not valid JSON ({error})") from None
            if not isinstance(tree, dict) or not isinstance(tree.get("object", ""), str):
                raise UsageError(f"{summary}: not a session summary (a JSON object naming it)")


def check_cell_args(args: argparse.Namespace) -> None:
    """``cell``: the object, the scenario and its overrides, the ``--save-cloud`` file."""
    check_object("--object", args.object)
    if args.scenario is not None:
        check_yaml_mapping_file(args.scenario, "--scenario")
    if args.scenario_text is not None:
        check_yaml_text("--scenario-text", args.scenario_text)
    if args.save_cloud is not None:
        check_output_file("--save-cloud", args.save_cloud, (".ply", ".pcd"))
