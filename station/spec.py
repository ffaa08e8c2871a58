"""The session spec: everything that defines a session, in one YAML file.

A :class:`SessionSpec` is written to ``<session folder>/session.yaml`` with Drake's
``yaml_dump_typed`` when a session starts, and read back with ``yaml_load_typed`` by
``--resume``; ``--spec FILE`` starts a session from one (keys left out keep their defaults, an
unknown key is an error), so the planner's and the protocol's settings can be set from a file.
The file ends in a ``# crc32:`` line (:func:`hardprobe.session_files.seal_text`): ``--resume``
refuses a spec edited after the session started, and a folder from before the spec
(``session.json``). Example::

    object: raw_steak
    scenario: null          # the shipped default_scenario.yaml
    scenario_text: '{camera: {noise: {seed: 3}}}'
    session:
      num1: 10
      num2: 30
      strategy: paper
      protocol: {press_depth_mm: 4.0, press_step_mm: 0.4}

(No ``from __future__ import annotations``: ``yaml_load_typed`` reads the field types.)
"""

import dataclasses as dc
from pathlib import Path

from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from hardprobe.catalogue import DEFAULT_OBJECT, resolve_object
from hardprobe.session_files import seal_text
from hardprobe.station.scenario import Scenario, load_scenario
from hardprobe.station.session import SessionConfig

#: The spec's file name in a session folder.
SPEC_FILE = "session.yaml"


@dc.dataclass
class SessionSpec:
    """What a session explores, in which cell, and how.

    ``object``: a catalogue name or an SDF path (simulated cell), or the object's name (real
    cell). ``object_pose``: [x, y, z, roll, pitch, yaw] (m, rad) on the table, or None for the
    scenario's. ``scenario``: the scenario YAML (None: the shipped default), with
    ``scenario_text`` (YAML) merged over it. ``session``: the planner's and protocol's settings.
    """

    object: str = DEFAULT_OBJECT
    object_pose: list[float] | None = None
    scenario: str | None = None
    scenario_text: str = ""
    session: SessionConfig = dc.field(default_factory=SessionConfig)

    def load_scenario(self) -> Scenario:
        """The scenario of this spec (file, then ``scenario_text``; the sim's object and pose
        set from the spec)."""
        scenario = load_scenario(self.scenario, scenario_text=self.scenario_text or None)
        if scenario.driver == "sim":
            scenario.object.name = str(resolve_object(self.object)[1])
            if self.object_pose is not None:
                if len(self.object_pose) != 6:
                    raise ValueError("object_pose needs 6 numbers [x, y, z, roll, pitch, yaw]")
                scenario.object.pose = [float(v) for v in self.object_pose]
        return scenario


def load_spec(path: str | Path) -> SessionSpec:
    """Reads a spec file (validated)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"session spec {path} does not exist")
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
