"""``hardprobe scenario``: the documented scenario templates, read from the package's data (so
an installed hardprobe has them): the real cell's ``hardware/cell.yaml`` and the simulated
cell's ``station/default_scenario.yaml``."""

from __future__ import annotations

import argparse
import logging
from importlib.resources import files
from pathlib import Path

log = logging.getLogger("hardprobe.cli")

#: The template of each kind: (package, file name).
TEMPLATES = {
    "cell": ("hardprobe.hardware", "cell.yaml"),
    "sim": ("hardprobe.station", "default_scenario.yaml"),
}


def template_text(kind: str) -> str:
    """The text of the ``cell`` or ``sim`` template."""
    package, name = TEMPLATES[kind]
    return files(package).joinpath(name).read_text(encoding="utf-8")


def scenario_command(args: argparse.Namespace) -> int:
    """Prints the template, or writes it to ``--write FILE`` (an existing file only with
    ``--force``)."""
    kind = "sim" if args.sim else "cell"
    text = template_text(kind)
    if not args.write:
        print(text, end="")
        return 0
    path = Path(args.write)
    if path.exists() and not args.force:
        raise ValueError(f"--write {path}: the file exists (overwrite it with --force)")
    if not path.parent.is_dir():
        raise ValueError(f"--write {path}: the folder {path.parent} does not exist")
    path.write_text(text, encoding="utf-8")
    if kind == "cell":
        log.info(
            "wrote the real cell's template to %s: fill in robot.ip, load_cell.port and "
            "camera.X_WC, then: hardprobe run --scenario %s --dry-run",
            path,
            path,
        )
    else:
        log.info(
            "wrote the default simulated cell to %s: hardprobe simulate --scenario %s", path, path
        )
    return 0
