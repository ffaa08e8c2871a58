"""The ``hardprobe`` command line (the top layer: it may import every other).

Sub-commands:
  simulate  explore an object in the simulated cell (the main job)
  run       explore an object on the real cell (UR5e over RTDE, load cell, depth camera)
  compare   which of two explored objects is harder, and by how much
  objects   list the object catalogue
  cell      build the simulated cell, capture one camera frame and print a summary
  scenario  print or write the documented scenario templates (the real cell's, the sim's)
``simulate`` and ``run`` are one session command (:mod:`hardprobe.cli.session_command`) with
the same options. The Drake-heavy imports happen inside each command, so ``hardprobe --help``,
``hardprobe objects`` and ``hardprobe compare`` start fast.
"""

from __future__ import annotations

import argparse
import logging
import warnings

from hardprobe.catalogue import CATALOGUE, DEFAULT_OBJECT
from hardprobe.cli.exit_codes import EXIT_FAULT, EXIT_INTERRUPTED, exit_code_of
from hardprobe.cli.log_setup import configure_logging
from hardprobe.cli.validation import (
    check_cell_args,
    check_compare_args,
    check_session_args,
    show_warnings_as_lines,
)
from hardprobe.planning.strategies import DEFAULT_STRATEGY, STRATEGIES
from hardprobe.versions import versions

__all__ = ["EXIT_FAULT", "build_parser", "main"]

log = logging.getLogger("hardprobe.cli")


def _cmd_objects(args: argparse.Namespace) -> int:
    width = max(len(name) for name in CATALOGUE)
    for name, entry in CATALOGUE.items():
        marker = "*" if name == DEFAULT_OBJECT else " "
        print(f"{marker} {name:<{width}}  {entry.description}")
    print("(* = default; any SDF with compliant-hydroelastic collisions can be given by path)")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from hardprobe.compare import compare_sessions

    check_compare_args(args)
    c = compare_sessions(args.dir_a, args.dir_b)
    print(f"  {'session':<14} {'probes':>6} {'median N/mm':>12} {'map median N/mm':>16}")
    for name, n, med, mapped in (
        (c.name_a, c.probes_a, c.median_a, c.map_median_a),
        (c.name_b, c.probes_b, c.median_b, c.map_median_b),
    ):
        print(f"  {name:<14} {n:>6} {med:>12.4f} {mapped:>16.4f}")
    print(
        f"  ratio B/A of the median: {c.ratio:.3f} "
        f"({int(100 * c.confidence)} % bootstrap interval {c.ratio_low:.3f}-{c.ratio_high:.3f})"
    )
    print(c.verdict)
    return 0


def _cmd_cell(args: argparse.Namespace) -> int:
    check_cell_args(args)
    from hardprobe.cli.cell import cell_command
    from hardprobe.cli.session_command import open_meshcat

    return cell_command(args, open_meshcat(args.meshcat))


def _cmd_scenario(args: argparse.Namespace) -> int:
    from hardprobe.cli.templates import scenario_command

    return scenario_command(args)


def _cmd_simulate(args: argparse.Namespace) -> int:
    check_session_args(args, "sim")
    from hardprobe.cli.session_command import session_command

    return session_command(args, "sim")


def _cmd_run(args: argparse.Namespace) -> int:
    check_session_args(args, "hardware")
    from hardprobe.cli.session_command import session_command

    return session_command(args, "hardware")


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def _add_session_options(parser: argparse.ArgumentParser, scenario_help: str) -> None:
    """The options shared by ``simulate`` and ``run``: the spec, the planner, the scenario, the
    folder. A planner option left out keeps the spec's value (the default in brackets)."""
    parser.add_argument(
        "--spec",
        metavar="FILE.yaml",
        default=None,
        help="start from this session spec (planner and protocol settings; see docs/design.md)",
    )
    parser.add_argument(
        "--num1", type=_non_negative_int, default=None, help="GP1 (top surface, z-) probes (10)"
    )
    parser.add_argument(
        "--num2", type=_non_negative_int, default=None, help="GP2 (any face) probes (30)"
    )
    parser.add_argument(
        "--strategy",
        choices=STRATEGIES,
        default=None,
        help=f"how each next probe is chosen ({DEFAULT_STRATEGY}; paper is Algorithm 1's rule)",
    )
    parser.add_argument("--seed", type=int, default=None, help="planner seed (0)")
    _add_scenario_options(parser, scenario_help)
    parser.add_argument(
        "--out", default=None, help="session folder (default: results/<object>-<timestamp>)"
    )
    parser.add_argument(
        "--resume",
        metavar="DIR",
        default=None,
        help="continue the session in DIR from its session.yaml and probes.jsonl",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _add_scenario_options(parser: argparse.ArgumentParser, scenario_help: str) -> None:
    """``--scenario FILE`` and ``--scenario-text YAML``, as Drake's ``hardware_sim``."""
    parser.add_argument("--scenario", metavar="FILE.yaml", default=None, help=scenario_help)
    parser.add_argument(
        "--scenario-text",
        default=None,
        metavar="YAML",
        help="YAML merged over the scenario, e.g. '{depth_noise: {seed: 3}}'",
    )


def _add_object_option(parser: argparse.ArgumentParser, help_text: str, default=None) -> None:
    """``--object``, the one object flag; the old ``--object-name`` is refused naming it."""
    parser.add_argument("--object", default=default, help=help_text)
    parser.add_argument("--object-name", action=_Renamed, nargs="?", help=argparse.SUPPRESS)


class _Renamed(argparse.Action):
    """An option that was renamed: using it is a usage error naming the new one."""

    def __call__(self, parser, namespace, values, option_string=None):
        parser.error(f"{option_string} was renamed: use --object NAME")


def _add_verbosity(parser: argparse.ArgumentParser, default) -> None:
    parser.add_argument(
        "-v",
        "--verbose",
        action="count",
        default=default,
        help="more diagnostics on stderr (-v: debug messages and Drake's log)",
    )
    parser.add_argument(
        "-q",
        "--quiet",
        action="count",
        default=default,
        help="fewer diagnostics on stderr (-q: warnings and errors only, -qq: errors only)",
    )


def _version() -> str:
    """``hardprobe X (Drake Y, Python Z)``."""
    v = versions()
    return f"hardprobe {v['hardprobe']} (Drake {v['drake']}, Python {v['python']})"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hardprobe",
        description="Explore an object's hardness and geometry by active touch (UR5e + stylus).",
        epilog="Exit codes: 0 done, 1 runtime error (the session could not complete), 2 usage "
        "error or refused input, 3 a fault stopped the real cell, 130 interrupted.",
    )
    parser.add_argument("--version", action="version", version=_version())
    _add_verbosity(parser, 0)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    common = argparse.ArgumentParser(add_help=False)
    _add_verbosity(common, argparse.SUPPRESS)
    simulate = sub.add_parser(
        "simulate",
        parents=[common],
        help="explore an object in the simulated cell: camera, GP1 then GP2 probes, outputs",
        description="Explore an object in the simulated cell and write the session folder "
        "(session.yaml, probes.jsonl, probes.csv, hardness_map.ply, summary.json, figure.png).",
    )
    _add_object_option(simulate, f"catalogue name or SDF path ({DEFAULT_OBJECT})")
    simulate.add_argument(
        "--object-pose",
        nargs=6,
        type=float,
        metavar=("X", "Y", "Z", "ROLL", "PITCH", "YAW"),
        help="pose of the object's frame on the table (m, degrees); default: the table centre",
    )
    _add_session_options(simulate, "scenario YAML (default: the shipped default_scenario.yaml)")
    simulate.add_argument(
        "--meshcat",
        action="store_true",
        help="watch live in Meshcat (localhost URL printed at start)",
    )
    simulate.add_argument(
        "--record",
        action="store_true",
        help="also write meshcat.html, a self-contained replay of the session",
    )
    simulate.set_defaults(run=_cmd_simulate)
    _add_run_parser(sub, common)
    compare = sub.add_parser(
        "compare",
        parents=[common],
        help="which of two explored objects is harder, and by how much",
        description="Compare two session folders: ratio of median probed hardness (B/A) with a "
        "bootstrap interval, and the GP maps' medians.",
    )
    compare.add_argument("dir_a", help="session folder A (e.g. the raw steak)")
    compare.add_argument("dir_b", help="session folder B (e.g. the cooked steak)")
    compare.set_defaults(run=_cmd_compare)
    objects = sub.add_parser(
        "objects",
        parents=[common],
        help="list the object catalogue, one line each",
        description="List the catalogue's objects (name and what it models; * marks the "
        "default). simulate --object takes a name from it or the path of any SDF whose "
        "collisions are compliant-hydroelastic (docs/design.md §9).",
    )
    objects.set_defaults(run=_cmd_objects)
    cell = sub.add_parser(
        "cell",
        parents=[common],
        help="build the simulated cell, render the camera once, segment T0, print a summary",
        description="Build the simulated cell of the scenario with the object, render one "
        "depth frame, segment the object cloud T0 and print what the camera sees, where the "
        "stylus is and the station's ports: a quick check of a scenario or an object model, "
        "no probing.",
    )
    _add_object_option(cell, f"catalogue name or SDF path ({DEFAULT_OBJECT})", DEFAULT_OBJECT)
    _add_scenario_options(cell, "scenario YAML (default: the shipped default_scenario.yaml)")
    cell.add_argument("--meshcat", action="store_true", help="show the cell in Meshcat (localhost)")
    cell.add_argument(
        "--save-cloud", metavar="PATH.ply", help="write the segmented object cloud T0 (PLY)"
    )
    cell.set_defaults(run=_cmd_cell)
    _add_scenario_parser(sub, common)
    return parser


def _add_scenario_parser(sub, common) -> None:
    scenario = sub.add_parser(
        "scenario",
        parents=[common],
        help="print or write a documented scenario template (the real cell's by default)",
        description="Print a scenario template, or write it with --write FILE: the real "
        "cell's (driver: hardware; fill in the fields marked REQUIRED-BLANK, then 'hardprobe "
        "run --scenario FILE') or, with --sim, the default simulated cell. The templates are "
        "the package's own files, so an installed hardprobe has them.",
    )
    scenario.add_argument("--write", metavar="FILE.yaml", help="write the template to FILE")
    scenario.add_argument(
        "--sim", action="store_true", help="the simulated cell's default scenario instead"
    )
    scenario.add_argument(
        "--force", action="store_true", help="overwrite FILE if it exists (refused otherwise)"
    )
    scenario.set_defaults(run=_cmd_scenario)


def _add_run_parser(sub, common) -> None:
    run = sub.add_parser(
        "run",
        parents=[common],
        help="explore an object on the real cell (UR5e over RTDE, load cell, depth camera)",
        description="Run the session Diagram on the real cell in real time and write the session "
        "folder. A hardware fault stops the arm, logs the probe in progress as fault:<kind> and "
        f"exits with code {EXIT_FAULT}.",
    )
    _add_object_option(run, "name of the object (object)")
    _add_session_options(
        run,
        "cell scenario YAML with driver: hardware (required; 'hardprobe scenario --write "
        "cell.yaml' writes the template)",
    )
    run.add_argument(
        "--dry-run",
        action="store_true",
        help="connect, read joints, force and one cloud, check standoff reachability; no motion",
    )
    run.add_argument(
        "--dry-run-samples",
        type=_non_negative_int,
        default=20,
        help="candidates per phase checked by IK in a dry run (0 = all; 20)",
    )
    run.add_argument(
        "--yes", action="store_true", help="do not ask for confirmation before moving the arm"
    )
    run.add_argument(
        "--meshcat",
        action="store_true",
        help="show the arm (from its measured joints), the cloud and the map in Meshcat",
    )
    run.set_defaults(run=_cmd_run)


def main(argv: list[str] | None = None) -> int:
    """Runs the command; returns its exit code (:mod:`hardprobe.cli.exit_codes`)."""
    args = build_parser().parse_args(argv)
    configure_logging(args.verbose, args.quiet)
    try:
        with warnings.catch_warnings():
            show_warnings_as_lines()
            return args.run(args)
    except (ValueError, OSError, RuntimeError) as error:
        log.error("%s", error)
        log.debug("where it was raised", exc_info=True)
        return exit_code_of(error)
    except KeyboardInterrupt:
        log.error("interrupted")
        return EXIT_INTERRUPTED
