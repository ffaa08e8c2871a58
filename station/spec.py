"""The session spec: everything that defines a session, in one YAML file.

A :class:`SessionSpec` is written to ``<session folder>/session.yaml`` with Drake's
``yaml_dump_typed`` when a session starts, and read back with ``yaml_load_typed`` by
``--resume``; ``--spec FILE`` starts a session from one (keys left out keep their defaults, an
unknown key is an error), so the planner's and the protocol's settings can be set from a file.
A folder from before the spec (``session.json``) is refused with a message. The written spec
also records what the session ran with: ``versions`` (hardprobe, Drake, Python) and
``effective_scenario``, the whole scenario after ``scenario_text`` with every default written
out; a spec given with ``--spec`` needs neither. The written file ends in a ``# crc32:`` line
(:func:`hardprobe.session_files.seal_text`): ``--resume`` refuses a spec edited after the
session started. Example::

    object: raw_steak
    object_pose: {translation: [0.02, 0.0, 0.0], rotation: !Rpy {deg: [0.0, 0.0, 15.0]}}
    scenario: null          # the shipped default_scenario.yaml
    scenario_text: '{depth_noise: {seed: 3}}'
    session:
      num1: 10
      num2: 30
      strategy: paper
      protocol: {press_depth_mm: 4.0, press_step_mm: 0.4}
    versions: {hardprobe: 0.1.0, drake: 1.51.1, python: 3.11.7}
    effective_scenario: {driver: sim, ...}

(No ``from __future__ import annotations``: ``yaml_load_typed`` reads the field types.)
"""

import dataclasses as dc
from pathlib import Path

from pydrake.common.schema import Transform
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from hardprobe.catalogue import DEFAULT_OBJECT, resolve_object
from hardprobe.session_files import seal_text
from hardprobe.station.scenario import Scenario, ScenarioError, load_scenario
from hardprobe.station.session import SessionConfig
from hardprobe.yaml_check import SchemaError, check_tree, parse_yaml

#: The spec's file name in a session folder.
SPEC_FILE = "session.yaml"


@dc.dataclass
class SessionSpec:
    """What a session explores, in which cell, and how.

    ``object``: a catalogue name or an SDF path (simulated cell), or the object's name (real
    cell). ``object_pose``: X_WO on the table (a Transform, degrees), or None for the
    scenario's. ``scenario``: the scenario YAML (None: the shipped default), with
    ``scenario_text`` (YAML) merged over it. ``session``: the planner's and protocol's settings.
    ``versions`` and ``effective_scenario``: what the session ran with (written when it starts,
    see the module docstring; not read to build the session).
    """

    object: str = DEFAULT_OBJECT
    object_pose: Transform | None = None
    scenario: str | None = None
    scenario_text: str = ""
    session: SessionConfig = dc.field(default_factory=SessionConfig)
    versions: dict[str, str] = dc.field(default_factory=dict)
    effective_scenario: Scenario | None = None

    def load_scenario(self) -> Scenario:
        """The scenario of this spec (file, then ``scenario_text``; the sim's object and pose
        set from the spec)."""
        scenario = load_scenario(self.scenario, scenario_text=self.scenario_text or None)
        if scenario.driver == "sim":
            scenario.object.name = str(resolve_object(self.object)[1])
            if self.object_pose is not None:
                scenario.object.pose = self.object_pose
        return scenario


def load_spec(path: str | Path) -> SessionSpec:
    """Reads a spec file (checked against the schema first: one line naming the file and the
    key; validated)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"session spec {path} does not exist")
    try:
        tree = parse_yaml(path.read_text(encoding="utf-8"), str(path))
    except SchemaError as error:
        raise ScenarioError(str(error)) from None
    try:
        check_tree(SessionSpec, tree, "")
    except SchemaError as error:
        raise ScenarioError(f"{path}: {error}") from None
    try:
        spec = yaml_load_typed(schema=SessionSpec, filename=str(path))
    except RuntimeError as error:  # Drake's YAML errors: the first line names the key
        raise ValueError(f"{path}: {str(error).splitlines()[0]}") from None
    spec.session.validate()
    return spec


def write_spec(spec: SessionSpec, folder: Path) -> Path:
    """Writes ``spec`` to ``folder/session.yaml``, sealed with its CRC-32 (a ``# crc32:`` line,
    checked on ``--resume``); returns the path."""
    path = Path(folder) / SPEC_FILE
    path.write_text(seal_text(yaml_dump_typed(spec)))
    return path


def read_spec(folder: str | Path) -> SessionSpec:
    """The spec of a session folder, for ``--resume`` (the command line checked the folder
    first: :func:`hardprobe.cli.validation.check_resume`)."""
    return load_spec(Path(folder) / SPEC_FILE)
