"""The ``hardprobe`` command line.

Sub-commands:
  simulate  explore an object in the simulated cell (the main job)
  compare   which of two explored objects is harder, and by how much
  objects   list the object catalogue
  cell      build the simulated cell, capture one camera frame and print a summary
  run       explore an object on the real cell (UR5e over RTDE, load cell, depth camera)
The Drake-heavy imports happen inside each command, so ``hardprobe --help`` and
``hardprobe objects`` start fast.
"""

from __future__ import annotations

import argparse
import sys
import time

from hardprobe.catalogue import CATALOGUE, DEFAULT_OBJECT


def _cmd_objects(args: argparse.Namespace) -> int:
    width = max(len(name) for name in CATALOGUE)
    for name, entry in CATALOGUE.items():
        marker = "*" if name == DEFAULT_OBJECT else " "
        print(f"{marker} {name:<{width}}  {entry.description}")
    print("(* = default; any SDF with compliant-hydroelastic collisions can be given by path)")
    return 0


def _cmd_cell(args: argparse.Namespace) -> int:
    import numpy as np

    from hardprobe.station import load_scenario, make_station

    scenario = load_scenario(args.scenario)
    scenario.object.name = args.object
    meshcat = _open_meshcat(args.meshcat)
    t0 = time.perf_counter()
    station = make_station(scenario, meshcat)
    context = station.CreateDefaultContext()
    station.GetInputPort("ur5e.position").FixValue(context, scenario.arm.initial_q)
    t_build = time.perf_counter() - t0
    t0 = time.perf_counter()
    cloud = station.GetOutputPort("camera.point_cloud").Eval(context).xyzs().T
    t_render = time.perf_counter() - t0
    finite = cloud[np.all(np.isfinite(cloud), axis=1)]
    above = finite[(np.abs(finite[:, 0]) < 0.15) & (np.abs(finite[:, 1]) < 0.15)]
    above = above[above[:, 2] > 0.003]
    plant = station.GetSubsystemByName("plant")
    plant_context = plant.GetMyContextFromRoot(context)
    p_WB = plant.GetFrameByName("ball_center").CalcPoseInWorld(plant_context).translation()
    force = station.GetOutputPort("stylus.force").Eval(context)[0]
    print(f"hardprobe simulated cell: object {args.object!r}")
    print(f"  built in {t_build:.2f} s; one depth frame rendered in {t_render:.2f} s")
    print(f"  camera: {len(finite)} valid points, {len(above)} above the table in the probing area")
    if len(above):
        lo, hi = above.min(axis=0), above.max(axis=0)
        print(
            f"  object seen: x {lo[0]:+.3f}..{hi[0]:+.3f}  y {lo[1]:+.3f}..{hi[1]:+.3f}  "
            f"top z {hi[2]:.4f} m"
        )
    print(
        f"  stylus ball centre at {np.round(p_WB, 4).tolist()} m; "
        f"cell reads {force:+.3f} N (untared)"
    )
    print(
        "  station ports: "
        + ", ".join(
            station.get_output_port(i).get_name() for i in range(station.num_output_ports())
        )
    )
    from hardprobe.perception import SegmentationConfig, segment_object

    t0 = time.perf_counter()
    t_zero = segment_object(
        finite, SegmentationConfig(camera_position=tuple(scenario.camera.position))
    )
    print(
        f"  segmented object cloud T0: {len(t_zero.points)} points "
        f"({time.perf_counter() - t0:.2f} s)"
    )
    if meshcat is not None:
        from hardprobe.station.session_view import SessionView

        SessionView(meshcat).show_raw_cloud(t_zero.points)
    if args.save_cloud:
        import open3d as o3d

        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(t_zero.points))
        pcd.normals = o3d.utility.Vector3dVector(t_zero.normals)
        o3d.io.write_point_cloud(args.save_cloud, pcd)
        print(f"  wrote T0 with its normals to {args.save_cloud}")
    if meshcat is not None:
        from pydrake.systems.analysis import Simulator

        Simulator(station, context).AdvanceTo(0.01)
        input("Meshcat shows the cell; press Enter to exit. ")
    return 0


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


SESSION_KEYS = ("object", "object_pose", "num1", "num2", "strategy", "seed", "scenario")


def _session_options(args: argparse.Namespace) -> dict:
    """The options that define a session; on --resume they come from its session.json."""
    import json
    from pathlib import Path

    if args.resume:
        folder = Path(args.resume)
        path = folder / "session.json"
        if not path.is_file():
            raise FileNotFoundError(f"{path} does not exist: {folder} is not a session folder")
        options = json.loads(path.read_text())
        options["out"] = str(folder)
        return options
    options = {key: getattr(args, key) for key in SESSION_KEYS}
    if options["num1"] + options["num2"] == 0:
        raise ValueError("--num1 plus --num2 must be at least 1")
    options["out"] = args.out
    return options


def _cmd_simulate(args: argparse.Namespace) -> int:
    import json
    from datetime import datetime
    from pathlib import Path

    from hardprobe.catalogue import resolve_object

    options = _session_options(args)
    name, path = resolve_object(options["object"])
    out = Path(options["out"] or f"results/{name}-{datetime.now():%Y%m%d-%H%M%S}")

    from hardprobe.station import load_scenario
    from hardprobe.station.session import SessionConfig, run_session

    scenario = load_scenario(options["scenario"])
    if scenario.driver != "sim":
        raise ValueError("simulate needs a scenario with driver: sim (use 'hardprobe run')")
    scenario.object.name = str(path)
    if options["object_pose"] is not None:
        scenario.object.pose = [float(v) for v in options["object_pose"]]
    config = SessionConfig(
        num1=options["num1"],
        num2=options["num2"],
        strategy=options["strategy"],
        seed=options["seed"],
    )
    out.mkdir(parents=True, exist_ok=True)
    if not args.resume:
        if (out / "probes.jsonl").exists():
            raise ValueError(f"{out} already holds a session; use --resume {out} or another --out")
        saved = {key: options[key] for key in SESSION_KEYS}
        (out / "session.json").write_text(json.dumps(saved, indent=2) + "\n")
    meshcat = _open_meshcat(args.meshcat or args.record)
    print(
        f"hardprobe simulate: {name}, {config.num1} + {config.num2} probes, "
        f"strategy {config.strategy}, seed {config.seed} -> {out}"
    )
    outcome = run_session(
        scenario,
        config,
        out,
        object_name=name,
        meshcat=meshcat,
        record=args.record,
        resume=bool(args.resume),
        progress=not args.no_progress,
    )
    _print_outcome(outcome)
    if outcome.interrupted:
        print(f"interrupted: resume with  hardprobe simulate --resume {out}")
        return 130
    return 0 if outcome.completed else 1


def _print_outcome(outcome) -> None:
    s = outcome.summary
    statuses = ", ".join(f"{k} {v}" for k, v in sorted(s["statuses"].items()))
    median = s.get("median_hardness_n_per_mm")
    rows = [
        ("object", s["object"]),
        ("probes", f"{s['probes']} ({statuses})"),
        ("median probed hardness", "-" if median is None else f"{median:.4f} N/mm"),
        ("robot (simulated) time", f"{outcome.sim_time:.1f} s"),
        ("wall time", f"{outcome.wall_time:.1f} s"),
        ("outputs", str(outcome.out_dir)),
    ]
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        print(f"  {key:<{width}}  {value}")


RUN_KEYS = ("object_name", "num1", "num2", "strategy", "seed", "scenario")

#: Exit code of a session the real cell stopped (a hardware fault).
EXIT_FAULT = 3


def _run_options(args: argparse.Namespace) -> dict:
    """The options of a real-cell session; on --resume they come from its session.json."""
    import json
    from pathlib import Path

    if args.resume:
        path = Path(args.resume) / "session.json"
        if not path.is_file():
            raise FileNotFoundError(f"{path} does not exist: {args.resume} is not a session folder")
        options = json.loads(path.read_text())
        missing = [key for key in RUN_KEYS if key not in options]
        if missing:
            raise ValueError(f"{path} is not a 'hardprobe run' session (no {', '.join(missing)})")
        options["out"] = args.resume
        return options
    if args.scenario is None:
        raise ValueError("run needs --scenario CELL.yaml (see hardware/cell.yaml)")
    options = {key: getattr(args, key) for key in RUN_KEYS}
    if options["num1"] + options["num2"] == 0:
        raise ValueError("--num1 plus --num2 must be at least 1")
    options["scenario"] = str(Path(args.scenario).resolve())  # a resume may start elsewhere
    options["out"] = args.out
    return options


def _load_cell_scenario(path: str):
    """The scenario of ``path``, which must drive the real cell (``driver: hardware``)."""
    from hardprobe.station import load_scenario

    scenario = load_scenario(path)
    if scenario.driver != "hardware":
        raise ValueError(f"{path} has driver: {scenario.driver}; 'run' needs driver: hardware")
    scenario.hardware.validate()
    return scenario


def _confirm_motion(scenario) -> None:
    """Asks on the terminal before the arm moves; refuses without a terminal or on EOF."""
    if not sys.stdin.isatty():
        raise ValueError("refusing to move the arm: stdin is not a terminal (confirm with --yes)")
    robot = scenario.hardware.robot
    try:
        answer = input(f"The UR5e at {robot.ip} will move. Is the cell clear? [y/N] ")
    except EOFError:
        answer = ""
    if answer.strip().lower() not in ("y", "yes"):
        raise ValueError("not confirmed: the arm was not moved")


def _dry_run(scenario, config, samples: int) -> int:
    """Connects, reads joints, force and one cloud, then checks standoff reachability by IK.

    The station's command input stays unconnected, so no command is ever sent; the station is
    closed (its cell process ended, the arm's script stopped) before the reachability check,
    which needs nothing more from the cell.
    """
    import numpy as np
    from pydrake.systems.analysis import Simulator

    from hardprobe.hardware.station import make_hardware_station
    from hardprobe.station.session import check_reachability

    station = make_hardware_station(scenario)
    try:
        simulator = Simulator(station)
        simulator.Initialize()
        context = simulator.get_context()
        station.check(context)
        q = np.array(station.GetOutputPort("ur5e.position_measured").Eval(context))
        force = float(station.GetOutputPort("stylus.force").Eval(context)[0])
        points = np.asarray(station.GetOutputPort("camera.point_cloud").Eval(context).xyzs()).T
    finally:
        station.close()
    points = points[np.all(np.isfinite(points), axis=1)]
    print(f"  joints (rad)  {np.round(q, 4).tolist()}")
    print(f"  stylus force  {force:+.3f} N (tared)")
    print(f"  camera cloud  {len(points)} points")
    for r in check_reachability(scenario, config, points, q, samples):
        print(
            f"  phase {r.phase}: {r.reachable}/{r.checked} checked standoff poses reachable "
            f"({r.candidates} candidates)"
        )
    print("dry run: nothing was moved")
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from datetime import datetime
    from pathlib import Path

    from hardprobe.station.session import SessionConfig

    options = _run_options(args)
    scenario = _load_cell_scenario(options["scenario"])
    config = SessionConfig(
        num1=options["num1"],
        num2=options["num2"],
        strategy=options["strategy"],
        seed=options["seed"],
    )
    name = options["object_name"]
    print(
        f"hardprobe run: {name} on the UR5e at {scenario.hardware.robot.ip}, "
        f"{config.num1} + {config.num2} probes, strategy {config.strategy}, seed {config.seed}"
    )
    try:
        if args.dry_run:
            return _dry_run(scenario, config, args.dry_run_samples)
        out = Path(options["out"] or f"results/{name}-{datetime.now():%Y%m%d-%H%M%S}")
        if not args.resume and (out / "probes.jsonl").exists():
            raise ValueError(f"{out} already holds a session; use --resume {out} or another --out")
        if not args.yes:
            _confirm_motion(scenario)
        meshcat = _open_meshcat(args.meshcat)
        return _run_on_cell(
            scenario, config, out, options, bool(args.resume), args.no_progress, meshcat
        )
    except OSError as error:  # connection, serial port or camera: one line, no traceback
        if isinstance(error, FileNotFoundError):
            raise
        print(f"hardprobe: error: {error}", file=sys.stderr)
        return 2


def _open_meshcat(wanted: bool):
    """A Meshcat server on localhost (its URL printed), or None."""
    if not wanted:
        return None
    from pydrake.geometry import Meshcat, MeshcatParams

    meshcat = Meshcat(MeshcatParams(host="localhost"))
    print(f"Meshcat: {meshcat.web_url()}")
    return meshcat


def _run_on_cell(
    scenario, config, out, options: dict, resume: bool, no_progress: bool, meshcat=None
) -> int:
    """Runs the session Diagram on the hardware station, which is closed whatever happens;
    with ``meshcat`` the arm is drawn from its measured joints, with the cloud and the map."""
    import json

    from hardprobe.hardware.station import make_hardware_station
    from hardprobe.station.session import run_session

    out.mkdir(parents=True, exist_ok=True)
    if not resume:
        saved = {key: options[key] for key in RUN_KEYS}
        (out / "session.json").write_text(json.dumps(saved, indent=2) + "\n")
    stations = []

    def connect():
        stations.append(make_hardware_station(scenario))
        return stations[-1]

    try:
        outcome = run_session(
            scenario,
            config,
            out,
            object_name=options["object_name"],
            resume=resume,
            progress=not no_progress,
            station=connect,
            meshcat=meshcat,
        )
    finally:
        for station in stations:
            station.close()
    _print_outcome(outcome)
    if outcome.fault:
        print(
            f"hardprobe: stopped by {outcome.fault}; the arm is halted, {len(outcome.records)} "
            f"probes are in {out / 'probes.jsonl'} (resume with --resume {out})",
            file=sys.stderr,
        )
        return EXIT_FAULT
    if outcome.interrupted:
        print(f"interrupted: resume with  hardprobe run --resume {out}")
        return 130
    return 0 if outcome.completed else 1


def _cmd_compare(args: argparse.Namespace) -> int:
    from hardprobe.compare import compare_sessions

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


def _add_planner_options(parser: argparse.ArgumentParser) -> None:
    """The planner's options, shared by ``simulate`` and ``run``."""
    parser.add_argument(
        "--num1", type=_non_negative_int, default=10, help="GP1 (top surface, z-) probes (10)"
    )
    parser.add_argument(
        "--num2", type=_non_negative_int, default=30, help="GP2 (any face) probes (30)"
    )
    parser.add_argument(
        "--strategy",
        choices=("paper", "random", "grid", "travel"),
        default="paper",
        help="how each next probe is chosen (paper)",
    )
    parser.add_argument("--seed", type=int, default=0, help="planner seed (0)")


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
        "(probes.jsonl, probes.csv, hardness_map.ply, summary.json, figure.png).",
    )
    simulate.add_argument(
        "--object", default=DEFAULT_OBJECT, help=f"catalogue name or SDF path ({DEFAULT_OBJECT})"
    )
    simulate.add_argument(
        "--object-pose",
        nargs=6,
        type=float,
        metavar=("X", "Y", "Z", "ROLL", "PITCH", "YAW"),
        help="pose of the object's frame on the table (m, rad); default: the table centre",
    )
    _add_planner_options(simulate)
    simulate.add_argument(
        "--scenario",
        default=None,
        help="scenario YAML (default: the shipped default_scenario.yaml)",
    )
    simulate.add_argument(
        "--out", default=None, help="session folder (default: results/<object>-<timestamp>)"
    )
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
    simulate.add_argument(
        "--resume",
        metavar="DIR",
        default=None,
        help="continue the session in DIR from its probes.jsonl",
    )
    simulate.add_argument("--no-progress", action="store_true", help="no progress bar")
    simulate.set_defaults(run=_cmd_simulate)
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
    cell.add_argument("--meshcat", action="store_true", help="show the cell in Meshcat (localhost)")
    cell.add_argument(
        "--save-cloud", metavar="PATH.ply", help="write the segmented object cloud T0 (PLY)"
    )
    cell.set_defaults(run=_cmd_cell)
    _add_run_parser(sub)
    return parser


def _add_run_parser(sub) -> None:
    run = sub.add_parser(
        "run",
        help="explore an object on the real cell (UR5e over RTDE, load cell, depth camera)",
        description="Run the session Diagram on the real cell in real time and write the session "
        "folder. A hardware fault stops the arm, logs the probe in progress as fault:<kind> and "
        f"exits with code {EXIT_FAULT}.",
    )
    run.add_argument(
        "--scenario", default=None, help="cell scenario YAML with driver: hardware (required)"
    )
    run.add_argument("--object-name", default="object", help="name of the object (object)")
    _add_planner_options(run)
    run.add_argument(
        "--out", default=None, help="session folder (default: results/<object>-<timestamp>)"
    )
    run.add_argument("--resume", metavar="DIR", default=None, help="continue the session in DIR")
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
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    run.set_defaults(run=_cmd_run)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except (ValueError, FileNotFoundError, RuntimeError) as error:
        print(f"hardprobe: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hardprobe: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
