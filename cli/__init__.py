"""The ``hardprobe`` command line (the top layer: it may import every other).

Sub-commands:
  simulate  explore an object in the simulated cell (the main job)
  run       explore an object on the real cell (UR5e over RTDE, load cell, depth camera)
  compare   which of two explored objects is harder, and by how much
  objects   list the object catalogue
  cell      build the simulated cell, capture one camera frame and print a summary
``simulate`` and ``run`` are one session command (:mod:`hardprobe.cli.session_command`) with
the same options. The Drake-heavy imports happen inside each command, so ``hardprobe --help``,
``hardprobe objects`` and ``hardprobe compare`` start fast.
"""

from __future__ import annotations

import argparse
import sys
import warnings

from hardprobe.catalogue import CATALOGUE, DEFAULT_OBJECT
from hardprobe.cli.exit_codes import EXIT_FAULT
from hardprobe.cli.validation import (
    check_cell_args,
    check_compare_args,
    check_session_args,
    show_warnings_as_lines,
)
from hardprobe.planning.strategies import DEFAULT_STRATEGY, STRATEGIES

__all__ = ["EXIT_FAULT", "build_parser", "main"]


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
    parser.add_argument("--scenario", default=None, help=scenario_help)
    parser.add_argument(
        "--scenario-text",
        default=None,
        metavar="YAML",
        help="YAML merged over the scenario, e.g. '{camera: {noise: {seed: 3}}}'",
    )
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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hardprobe",
        description="Explore an object's hardness and geometry by active touch (UR5e + stylus).",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    simulate = sub.add_parser(
        "simulate",
        help="explore an object in the simulated cell: camera, GP1 then GP2 probes, outputs",
        description="Explore an object in the simulated cell and write the session folder "
        "(session.yaml, probes.jsonl, probes.csv, hardness_map.ply, summary.json, figure.png).",
    )
    simulate.add_argument(
        "--object", default=None, help=f"catalogue name or SDF path ({DEFAULT_OBJECT})"
    )
    simulate.add_argument(
        "--object-pose",
        nargs=6,
        type=float,
        metavar=("X", "Y", "Z", "ROLL", "PITCH", "YAW"),
        help="pose of the object's frame on the table (m, rad); default: the table centre",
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
    _add_run_parser(sub)
    compare = sub.add_parser(
        "compare",
        help="which of two explored objects is harder, and by how much",
        description="Compare two session folders: ratio of median probed hardness (B/A) with a "
        "bootstrap interval, and the GP maps' medians.",
    )
    compare.add_argument("dir_a", help="session folder A (e.g. the raw steak)")
    compare.add_argument("dir_b", help="session folder B (e.g. the cooked steak)")
    compare.set_defaults(run=_cmd_compare)
    objects = sub.add_parser("objects", help="list the object catalogue, one line each")
    objects.set_defaults(run=_cmd_objects)
    cell = sub.add_parser(
        "cell",
        help="build the simulated cell, render the camera once, segment T0, print a summary",
    )
    cell.add_argument("--object", default=DEFAULT_OBJECT, help="catalogue name or SDF path")
    cell.add_argument("--scenario", default=None, help="scenario YAML (default: the shipped one)")
    cell.add_argument(
        "--scenario-text", default=None, metavar="YAML", help="YAML merged over the scenario"
    )
    cell.add_argument("--meshcat", action="store_true", help="show the cell in Meshcat (localhost)")
    cell.add_argument(
        "--save-cloud", metavar="PATH.ply", help="write the segmented object cloud T0 (PLY)"
    )
    cell.set_defaults(run=_cmd_cell)
    return parser


def _add_run_parser(sub) -> None:
    run = sub.add_parser(
        "run",
        help="explore an object on the real cell (UR5e over RTDE, load cell, depth camera)",
        description="Run the session Diagram on the real cell in real time and write the session "
        "folder. A hardware fault stops the arm, logs the probe in progress as fault:<kind> and "
        f"exits with code {EXIT_FAULT}.",
    )
    run.add_argument("--object-name", default=None, help="name of the object (object)")
    _add_session_options(run, "cell scenario YAML with driver: hardware (required)")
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
    args = build_parser().parse_args(argv)
    try:
        with warnings.catch_warnings():
            show_warnings_as_lines()
            return args.run(args)
    except (ValueError, FileNotFoundError, RuntimeError) as error:
        print(f"hardprobe: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hardprobe: interrupted", file=sys.stderr)
        return 130
