"""``hardprobe simulate`` and ``hardprobe run``: one session command for both cells.

The options build a :class:`~hardprobe.station.spec.SessionSpec` (from ``--spec FILE`` if
given, then the command line; on ``--resume DIR`` from ``DIR/session.yaml``), the spec gives
the scenario (``--scenario`` then ``--scenario-text``), and the session runs on the simulated
station (``simulate``) or on the real cell's hardware station (``run``), which is closed
whatever happens.
"""

from __future__ import annotations

import argparse
import logging
import sys
from datetime import datetime
from pathlib import Path

from hardprobe.catalogue import resolve_object
from hardprobe.cli.exit_codes import EXIT_DONE, EXIT_FAULT, EXIT_INTERRUPTED, EXIT_RUNTIME
from hardprobe.cli.validation import resume_changes
from hardprobe.session_files import T0_NAME
from hardprobe.station.runner import SessionOutcome, run_session
from hardprobe.station.scenario import Scenario, pose
from hardprobe.station.spec import SPEC_FILE, SessionSpec, load_spec, read_spec, write_spec
from hardprobe.versions import versions

#: The command of each scenario driver.
COMMANDS = {"sim": "simulate", "hardware": "run"}

log = logging.getLogger("hardprobe.cli")


def session_spec(args: argparse.Namespace, driver: str) -> tuple[SessionSpec, Path | None]:
    """The spec of the session the options ask for, and its folder (None: a new timestamped
    one). On ``--resume`` both come from the session folder and the other options are unused."""
    if args.resume:
        return read_spec(args.resume), Path(args.resume)
    spec = load_spec(args.spec) if args.spec else SessionSpec()
    obj = args.object
    if obj is None and driver == "hardware" and not args.spec:
        obj = "object"
    if obj is not None:
        spec.object = obj
    if driver == "sim" and args.object_pose is not None:
        spec.object_pose = pose(*args.object_pose)
    if args.scenario is not None:
        spec.scenario = str(Path(args.scenario).resolve())  # a resume may start elsewhere
    if args.scenario_text is not None:
        spec.scenario_text = args.scenario_text
    if driver == "hardware" and spec.scenario is None:
        raise ValueError(
            "run needs --scenario CELL.yaml: 'hardprobe scenario --write cell.yaml' writes the "
            "documented template to fill in"
        )
    for key in ("num1", "num2", "strategy", "seed"):
        value = getattr(args, key)
        if value is not None:
            setattr(spec.session, key, value)
    spec.session.validate()
    if driver == "sim":
        path = Path(spec.object).expanduser()
        if path.is_file():
            spec.object = str(path.resolve())
    return spec, Path(args.out) if args.out else None


def cell_scenario(spec: SessionSpec, driver: str) -> Scenario:
    """The spec's scenario, which must be of ``driver``."""
    scenario = spec.load_scenario()
    if scenario.driver != driver:
        if driver == "sim":
            raise ValueError("simulate needs a scenario with driver: sim (use 'hardprobe run')")
        raise ValueError(
            f"{spec.scenario} has driver: {scenario.driver}; 'run' needs driver: hardware"
        )
    if driver == "hardware":
        scenario.hardware.validate()
    return scenario


def session_command(args: argparse.Namespace, driver: str) -> int:
    """Runs the session the options ask for on the cell of ``driver`` (``sim``/``hardware``).

    The options were checked first (:mod:`hardprobe.cli.validation`). A new session that fails
    before its first probe is logged leaves nothing behind: its ``session.yaml`` and the folders
    it created are removed."""
    spec, out = session_spec(args, driver)
    scenario = cell_scenario(spec, driver)
    config = spec.session
    name = resolve_object(spec.object)[0] if driver == "sim" else spec.object
    out = out or Path(f"results/{name}-{datetime.now():%Y%m%d-%H%M%S}")
    counts = f"{config.num1} + {config.num2} probes, strategy {config.strategy}, seed {config.seed}"
    if driver == "sim":
        log.info("hardprobe simulate: %s, %s -> %s", name, counts, out)
    else:
        log.info(
            "hardprobe run: %s on the UR5e at %s, %s", name, scenario.hardware.robot.ip, counts
        )
    if args.resume:
        changes = resume_changes(args)
        applied = f"; for this run only: {' '.join(changes)}" if changes else ""
        log.info("resuming %s with the settings of its session.yaml%s", out, applied)
    created = [] if args.resume else _missing_folders(out)
    try:
        if driver == "hardware" and args.dry_run:
            return dry_run(scenario, config, args.dry_run_samples)
        if driver == "hardware" and not args.yes:
            _confirm_motion(scenario)
        record = driver == "sim" and args.record
        meshcat = open_meshcat(args.meshcat or record)
        out.mkdir(parents=True, exist_ok=True)
        if not args.resume:
            spec.versions, spec.effective_scenario = versions(), scenario
            write_spec(spec, out)
        outcome = _run(scenario, spec, name, out, args, meshcat, record)
    except BaseException as error:
        if not args.resume:
            _remove_unstarted(out, created)
        if isinstance(error, OSError) and not isinstance(error, FileNotFoundError):
            # connection, serial port or camera: one line, no traceback
            log.error("%s", error)
            return EXIT_RUNTIME
        raise
    return _report(outcome, driver, out)


def _missing_folders(out: Path) -> list[Path]:
    """``out`` and its parents that do not exist yet, deepest first."""
    missing = []
    for folder in (out, *out.parents):
        if folder.exists():
            break
        missing.append(folder)
    return missing


def _remove_unstarted(out: Path, created: list[Path]) -> None:
    """Removes what a new session wrote when it logged no probe: its spec, its T0, an empty
    probe log, and the folders it created (if empty)."""
    probe_log = out / "probes.jsonl"
    if probe_log.is_file() and probe_log.stat().st_size > 0:
        return
    for path in (out / SPEC_FILE, out / T0_NAME, probe_log):
        if path.is_file():
            path.unlink()
    for folder in created:
        if folder.is_dir() and not any(folder.iterdir()):
            folder.rmdir()


def _run(scenario, spec, name, out, args, meshcat, record) -> SessionOutcome:
    """The session on the sim station, or on a hardware station closed whatever happens."""
    stations = []

    def connect():
        from hardprobe.hardware.station import make_hardware_station

        stations.append(make_hardware_station(scenario))
        return stations[-1]

    try:
        return run_session(
            scenario,
            spec.session,
            out,
            object_name=name,
            meshcat=meshcat,
            record=record,
            resume=bool(args.resume),
            progress=not args.no_progress,
            station=connect if scenario.driver == "hardware" else None,
        )
    finally:
        for station in stations:
            station.close()


def _report(outcome: SessionOutcome, driver: str, out: Path) -> int:
    print_outcome(outcome)
    command = COMMANDS[driver]
    if outcome.fault:
        log.error(
            "stopped by %s; the arm is halted, %d probes are in %s (resume with --resume %s)",
            outcome.fault,
            len(outcome.records),
            out / "probes.jsonl",
            out,
        )
        return EXIT_FAULT
    if outcome.interrupted:
        print(f"interrupted: resume with: hardprobe {command} --resume {out}")
        return EXIT_INTERRUPTED
    return EXIT_DONE if outcome.completed else EXIT_RUNTIME


def print_outcome(outcome: SessionOutcome) -> None:
    s = outcome.summary
    statuses = ", ".join(f"{k} {v}" for k, v in sorted(s["statuses"].items()))
    median = s.get("median_hardness_n_per_mm")
    rows = [
        ("object", s["object"]),
        ("probes", f"{s['probes']} ({statuses})"),
        ("median probed hardness", "-" if median is None else f"{median:.4f} N/mm"),
        ("robot (simulated) time", _times(s["robot_time_s"], outcome.sim_time, s)),
        ("wall time", _times(s["wall_time_s"], outcome.wall_time, s)),
        ("outputs", str(outcome.out_dir)),
    ]
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        print(f"  {key:<{width}}  {value}")


def _times(total: float, this_run: float, summary: dict) -> str:
    """A session's time (s), and this run's when the session had several runs."""
    runs = len(summary.get("segments", ()))
    return f"{total:.1f} s" + (f" ({runs} runs; this one {this_run:.1f} s)" if runs > 1 else "")


def open_meshcat(wanted: bool):
    """A Meshcat server on localhost, its URL logged once (Drake's own "listening" line is
    on the ``drake`` logger, shown from ``-v``), or None."""
    if not wanted:
        return None
    from pydrake.geometry import Meshcat, MeshcatParams

    meshcat = Meshcat(MeshcatParams(host="localhost"))
    log.info("Meshcat: %s", meshcat.web_url())
    return meshcat


def _confirm_motion(scenario: Scenario) -> None:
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


def dry_run(scenario: Scenario, config, samples: int) -> int:
    """Connects, reads joints, force and one cloud, then checks standoff reachability by IK.

    The station's command input stays unconnected, so no command is ever sent; the station is
    closed (its cell process ended, the arm's script stopped) before the reachability check,
    which needs nothing more from the cell.
    """
    import numpy as np
    from pydrake.systems.analysis import Simulator

    from hardprobe.hardware.station import make_hardware_station
    from hardprobe.station.reachability import check_reachability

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
