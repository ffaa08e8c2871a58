"""Speed of the whole loop, from the files of one real (simulated-cell) session.

A session folder (``hardprobe simulate``) holds ``summary.json`` (``wall_time_s``,
``robot_time_s``: simulated time, the time a real cell would spend) and ``probes.jsonl``
with each probe's phase times ``time_<phase>_s``. From them: wall and robot time, the
real-time factor (robot / wall), and robot time per probe split by phase.

Robot time of other strategies is *estimated* (not simulated): a least-squares line of the
session's measured travel time on the straight-line distance between consecutive targets
and whether the direction changes, plus the session's mean time of the other phases per
completed probe, applied to each strategy's target sequence in the benchmark. The first probe's
travel (from the home pose) is left out of the fit and of the estimate; the other phases
count for every probe.

Run as a script, it compares named settings (:data:`SETTINGS`: the simulated cell's plant
step, contact and ball mesh, the probe protocol and the travel legs) side by side in one run,
so old and new see the same machine load::

    .venv/bin/python -m benchmarks.speed probes [--settings old new] [--object raw_steak]
    .venv/bin/python -m benchmarks.speed session [--settings old new] [--num1 10 --num2 30]

``probes``: the station, the camera system (T0 captured once, its cloud's box the controller's
obstacle) and the probe controller probe :data:`PROBE_TARGETS` in turn (a few minutes).
``session``: the whole default session (``hardprobe simulate``: GP planner, 10 + 30 probes)
per setting, in a temporary folder. Both print wall and CPU s, robot s, real-time factor
(robot / wall) and robot s per CPU s (the real-time factor on an idle core: on a loaded
machine wall time measures the load), robot time per probe by phase, and each probe's
hardness against the first setting's (load-cell noise off unless ``--load-cell-noise``), with
the machine and command. A session's planner picks its next target from the probes so far, so
settings whose hardness differs by a few 0.1 % soon probe other targets; ``session
--same-targets`` then probes the first setting's session targets (in its order, with the
slow zones its probes had) with every setting, the first included, and prints their hardness
side by side. The same setting reads up to ~0.6 % apart on a soft lateral target in a session
and in this replay (the arm arrives along another path), so the replay compares every setting
along one path.

Settings with ``old_station`` put the station before the scaled ball back in (Drake's sphere
mesh for the ball, no joint speed limit) by patching ``hardprobe.station.sim_station``.

Length: ~680 lines because the settings compared, the fixed-target probe run and the session
run are printed side by side from one script.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses as dc
import json
import math
import os
import platform
import sys
import tempfile
import time
from pathlib import Path
from unittest import mock

import numpy as np

from hardprobe.probing.protocol import ProbeProtocol
from hardprobe.session_files import read_probe_log

#: Phases in the order the controller runs them.
PHASES = ("travel", "tare", "approach", "press", "retract")
#: The phase of each controller mode (the controller's own ``time_<phase>_s`` grouping).
_PHASE_OF_MODE = {**{p: p for p in PHASES}, "settle": "press", "backoff": "approach"}
#: Robot time (s) per ``AdvanceTo`` of ``probes``: its CPU is booked to the controller's mode
#: at the chunk's start (20 controller periods, so a phase's CPU is within ~one chunk per
#: change of mode).
CPU_CHUNK_S = 0.04


def read_session(folder: Path) -> dict:
    """Wall/robot time, real-time factor, per-phase robot time per probe of a session."""
    folder = Path(folder)
    summary_path, log_path = folder / "summary.json", folder / "probes.jsonl"
    for path in (summary_path, log_path):
        if not path.is_file():
            raise ValueError(f"{folder} is not a session folder: {path.name} is missing")
    summary = json.loads(summary_path.read_text())
    records = sorted(read_probe_log(log_path), key=lambda r: r["index"])
    if not records:
        raise ValueError(f"{log_path} holds no probes")
    per_phase = {p: [float(r.get(f"time_{p}_s") or 0.0) for r in records] for p in PHASES}
    wall, robot = float(summary["wall_time_s"]), float(summary["robot_time_s"])
    return {
        "folder": str(folder),
        "object": summary.get("object"),
        "strategy": summary.get("strategy"),
        "seed": summary.get("seed"),
        "probes": len(records),
        "statuses": summary.get("statuses"),
        "cloud_points": summary.get("raw_cloud_points"),
        "wall_time_s": wall,
        "robot_time_s": robot,
        "real_time_factor": robot / wall if wall > 0 else None,
        "wall_per_probe_s": wall / len(records),
        "robot_per_probe_s": robot / len(records),
        "phase_mean_s": {p: float(np.mean(v)) for p, v in per_phase.items()},
        "travel_model": travel_fit(records),
    }


def _legs(targets: list) -> tuple[np.ndarray, np.ndarray]:
    """(distance m, direction changed 0/1) of each leg between consecutive targets."""
    points = np.array([t[:3] for t in targets], float)
    dirs = [t[3] for t in targets]
    distance = np.linalg.norm(np.diff(points, axis=0), axis=1)
    change = np.array([a != b for a, b in zip(dirs[:-1], dirs[1:], strict=True)], float)
    return distance, change


def travel_fit(records: list[dict]) -> dict | None:
    """Travel time (s) ~ a + b * distance (m) + c * direction change, fitted on the session's
    legs after the first that end in a completed probe (``ok`` or ``overload``: an
    ``unreachable`` one never moves); None with fewer than 5 such legs. The other phases'
    mean is over the completed probes too."""
    targets = [[*r["target"], r["direction"]] for r in records]
    done = np.array([r.get("status", "ok") in ("ok", "overload") for r in records])
    if len(targets) < 2:
        return None
    distance, change = _legs(targets)
    keep = done[1:]
    if np.count_nonzero(keep) < 5:
        return None
    distance, change = distance[keep], change[keep]
    travel = np.array([float(r.get("time_travel_s") or 0.0) for r in records[1:]])[keep]
    columns = [np.ones_like(distance), distance]
    if 0 < change.sum() < change.size:
        columns.append(change)
    A = np.column_stack(columns)
    coef, *_ = np.linalg.lstsq(A, travel, rcond=None)
    residual = travel - A @ coef
    other = [
        sum(float(r.get(f"time_{p}_s") or 0.0) for p in PHASES if p != "travel")
        for r, ok in zip(records, done, strict=True)
        if ok
    ]
    return {
        "intercept_s": float(coef[0]),
        "per_metre_s": float(coef[1]),
        "direction_change_s": float(coef[2]) if len(coef) > 2 else None,
        "residual_rms_s": float(np.sqrt(np.mean(residual**2))),
        "legs": int(distance.size),
        "other_phases_per_probe_s": float(np.mean(other)),
    }


def estimated_robot_time(model: dict, targets: list) -> float:
    """Estimated robot time (s) of a target sequence under a :func:`travel_fit` model."""
    if len(targets) < 2:
        return math.nan
    distance, change = _legs(targets)
    travel = model["intercept_s"] + model["per_metre_s"] * distance
    if model["direction_change_s"] is not None:
        travel = travel + model["direction_change_s"] * change
    return float(travel.sum() + model["other_phases_per_probe_s"] * len(targets))


# --------------------------------------------------------------------- settings side by side
#: The protocol's speed and settle numbers before issue 13 (the rest kept the defaults).
OLD_PROTOCOL = {
    "press_speed_mm_s": 4.0,
    "settle_min_s": 0.04,
    "approach_speed_mm_s": 5.0,
    "approach_distance_mm": 10.0,
    "fast_speed_mm_s": 20.0,
    "retract_speed_mm_s": 20.0,
    "line_accel_mm_s2": 100.0,
    "stop_accel_mm_s2": 1000.0,
    "tare_settle_s": 0.1,
    "press_accel_mm_s2": 100.0,
    "joint_speed_rad_s": 2.0,
    "joint_accel_rad_s2": 3.0,
}
#: The protocol's press and tare numbers in main before this round (the rest as today).
MAIN_PROTOCOL = {"press_speed_mm_s": 8.0, "press_accel_mm_s2": 500.0, "tare_settle_s": 0.1}
#: Expected-surface stds (m) of the default session's targets (its planner: GP1's predictive
#: std on top, the cloud's spread on the camera-side face).
SESSION_STDS = {"z-": 0.0002, "x-": 0.001, "y-": 0.001}
#: The simulated cell before issue 13: 1 ms plant step, R/10 ball mesh.
OLD_CELL = "plant_config: {time_step: 0.001}\nball_resolution_hint: 0.00025\n"
#: The simulated cell of main before this round: 4 ms plant step, R/10 ball mesh.
MAIN_CELL = "plant_config: {time_step: 0.004}\nball_resolution_hint: 0.00025\n"


@dc.dataclass(frozen=True)
class Setting:
    """A named variant: YAML merged over the default scenario, ProbeProtocol fields over its
    defaults, and whether the camera's render engine stays in the SceneGraph after T0 (as
    before issue 13: its poses were updated on every plant step)."""

    description: str
    scenario: str = ""
    protocol: dict = dc.field(default_factory=dict)
    keep_renderer: bool = False
    #: ``probes``: the expected surface's std (m) its targets carry, per direction (as the
    #: session's planner gives them: GP1's ~0.2 mm on top, the cloud's ~1 mm on the x+ face);
    #: None: no std, so the fixed ``approach_distance_mm`` slow zone (before issue 13).
    surface_std: dict | None = None
    #: Travel through the safe height above the box on every long move, as all code before
    #: the direct legs of :func:`hardprobe.systems.probe_planning.plan_travel` did.
    via_travel: bool = True
    #: The station before the scaled ball: the ball is Drake's own sphere mesh at the scenario's
    #: resolution (inside the sphere, not the mesh of :mod:`hardprobe.models.ball_mesh` scaled
    #: to it) and commands reach the joint servo without the joint
    #: speed limit.
    old_station: bool = True
    #: Code of earlier rounds put back by name (:data:`LEGACY`), to compare a change that keeps
    #: the numbers with the code before it in one run.
    legacy: tuple[str, ...] = ()


SETTINGS: dict[str, Setting] = {
    "old": Setting(
        "before issue 13: 1 ms step, R/10 ball, old protocol, renderer kept",
        OLD_CELL,
        OLD_PROTOCOL,
        keep_renderer=True,
    ),
    "old_norender": Setting("old, renderer removed after T0", OLD_CELL, OLD_PROTOCOL),
    "step2": Setting(
        "old, plant step 2 ms",
        "plant_config: {time_step: 0.002}\nball_resolution_hint: 0.00025\n",
        OLD_PROTOCOL,
    ),
    "step4": Setting(
        "old, plant step 4 ms",
        "plant_config: {time_step: 0.004}\nball_resolution_hint: 0.00025\n",
        OLD_PROTOCOL,
    ),
    "step8": Setting(
        "old, plant step 8 ms",
        "plant_config: {time_step: 0.008}\nball_resolution_hint: 0.00025\n",
        OLD_PROTOCOL,
    ),
    "ball_r5": Setting(
        "old, ball mesh R/5",
        "plant_config: {time_step: 0.001}\nball_resolution_hint: 0.0005\n",
        OLD_PROTOCOL,
    ),
    "sap": Setting(
        "old, SAP contact",
        "plant_config: {time_step: 0.001, discrete_contact_approximation: sap}\n"
        "ball_resolution_hint: 0.00025\n",
        OLD_PROTOCOL,
    ),
    "new_cell": Setting("the shipped cell, old protocol", "", OLD_PROTOCOL, old_station=False),
    "fixed_zone": Setting(
        "the shipped defaults with main's protocol (fixed 10 mm slow zone, 3 rad/s^2)",
        protocol={**MAIN_PROTOCOL, "approach_min_mm": 10.0, "joint_accel_rad_s2": 3.0},
        old_station=False,
    ),
    "new": Setting(
        "the shipped defaults (cell, protocol, direct travel legs; slow zone from the std)",
        surface_std=SESSION_STDS,
        via_travel=False,
        old_station=False,
    ),
    "main": Setting(
        "main before this round: 4 ms step, R/10 ball, travel via the safe height",
        MAIN_CELL,
        MAIN_PROTOCOL,
        surface_std=SESSION_STDS,
    ),
    "main_step8": Setting(
        "main, plant step 8 ms",
        "plant_config: {time_step: 0.008}\nball_resolution_hint: 0.00025\n",
        MAIN_PROTOCOL,
        surface_std=SESSION_STDS,
    ),
    "main_ball_r5": Setting(
        "main, ball mesh R/5 (0.5 mm)",
        "plant_config: {time_step: 0.004}\nball_resolution_hint: 0.0005\n",
        MAIN_PROTOCOL,
        surface_std=SESSION_STDS,
    ),
    "main_direct": Setting(
        "main with the direct travel leg",
        MAIN_CELL,
        MAIN_PROTOCOL,
        surface_std=SESSION_STDS,
        via_travel=False,
    ),
    "accel3": Setting(
        "new with the travel at 3 rad/s^2 (before the arrival check)",
        protocol={**MAIN_PROTOCOL, "joint_accel_rad_s2": 3.0},
        surface_std=SESSION_STDS,
        old_station=False,
    ),
    "cell4": Setting(
        "today's protocol and travel on the cell before the scaled ball: 4 ms step, Drake's R/10 "
        "sphere, no joint speed limit",
        MAIN_CELL,
        surface_std=SESSION_STDS,
        via_travel=False,
    ),
    "new_step8": Setting(
        "new with an 8 ms plant step",
        "plant_config: {time_step: 0.008}\n",
        surface_std=SESSION_STDS,
        via_travel=False,
        old_station=False,
    ),
    "new_step6": Setting(
        "new with a 6 ms plant step",
        "plant_config: {time_step: 0.006}\n",
        surface_std=SESSION_STDS,
        via_travel=False,
        old_station=False,
    ),
    "new_ball25": Setting(
        "new with the R/2.5 ball (1 mm hint, 128 triangles) scaled to the sphere",
        "ball_resolution_hint: 0.001\n",
        surface_std=SESSION_STDS,
        via_travel=False,
        old_station=False,
    ),
    "round3": Setting(
        "new with the code before round 4 (the load cell's force computed on every sample, "
        "the arm's base and shoulder colliding with the table)",
        surface_std=SESSION_STDS,
        via_travel=False,
        old_station=False,
        legacy=("sensor_every_sample", "base_on_table"),
    ),
    "new_table_contact": Setting(
        "new with the arm's base and shoulder colliding with the table (as before round 4)",
        surface_std=SESSION_STDS,
        via_travel=False,
        old_station=False,
        legacy=("base_on_table",),
    ),
    "new_cmd4": Setting(
        "new with a 4 ms command period (controller, interpolator, speed limit)",
        "arm: {command_period: 0.004}\n",
        surface_std=SESSION_STDS,
        via_travel=False,
        old_station=False,
    ),
}

#: Fixed targets of ``probes`` on the raw steak (13 x 10.5 x 2.5 cm, lean 47 kPa, fat cap
#: 25 kPa on its +y side): (p_WT m, direction), in this order. Lateral probes 18 mm up on the
#: camera-side and the fat-side faces, top probes on lean and fat, and last a top probe on the
#: lean/fat seam (y = 32.5 mm), whose slope moves most with the cell's numbers (issue 13).
PROBE_TARGETS: tuple[tuple[tuple[float, float, float], str], ...] = (
    ((0.065, -0.01, 0.018), "x-"),
    ((0.0, -0.01, 0.025), "z-"),
    ((-0.02, 0.0525, 0.018), "y-"),
    ((-0.04, -0.03, 0.025), "z-"),
    ((0.03, 0.042, 0.025), "z-"),
    ((0.02, 0.0325, 0.025), "z-"),
)


def scenario_of(setting: Setting, object_name: str, load_cell_noise: bool):
    """The default scenario with ``setting``'s YAML, the object and the load-cell noise."""
    from pydrake.common.yaml import yaml_load_typed

    from hardprobe.station.scenario import Scenario, load_scenario

    scenario = load_scenario()
    if setting.scenario:
        scenario = yaml_load_typed(schema=Scenario, data=setting.scenario, defaults=scenario)
    scenario.object.name = object_name
    scenario.load_cell.noise_enabled = load_cell_noise
    return scenario


def protocol_of(setting: Setting) -> ProbeProtocol:
    return ProbeProtocol(**setting.protocol)


def _patched(setting: Setting, stack: contextlib.ExitStack) -> None:
    """Enters the patches that stand in for main's code in ``setting`` (the travel always via
    the safe height)."""
    from hardprobe.station import sim_station
    from hardprobe.systems import probe_planning

    if setting.via_travel:
        stack.enter_context(mock.patch.object(probe_planning, "stylus_clear", _never_clear))
    if setting.old_station:
        stack.enter_context(mock.patch.object(sim_station, "_set_ball_mesh", _drake_sphere))
        stack.enter_context(mock.patch.object(sim_station, "_joint_speed_limits", _no_limits))
    for name in setting.legacy:
        owner, attribute, value = LEGACY[name]()
        stack.enter_context(mock.patch.object(owner, attribute, value))


def _sensor_every_sample():
    """The load cell before round 4: the ideal force computed on every sample."""
    from hardprobe.systems.stylus_force_sensor import StylusForceSensor

    return StylusForceSensor, "sampled_force", StylusForceSensor.ideal_force


def _base_on_table():
    """The station before round 4: the arm's base and shoulder collide with the table."""
    from hardprobe.station import sim_station

    return sim_station, "_filter_base_on_table", _no_filter


def _no_filter(plant, scene_graph, arm) -> None:
    """Stands in for ``_filter_base_on_table``: no filter."""


#: Patches that put an earlier round's code back (``Setting.legacy``): name -> a function
#: returning (owner, attribute, stand-in).
LEGACY = {"sensor_every_sample": _sensor_every_sample, "base_on_table": _base_on_table}


def _drake_sphere(plant, scene_graph, hint: float) -> None:
    """Stands in for ``_set_ball_mesh`` in the old station: the ball stays the stylus model's
    sphere, which Drake meshes at the scenario's ``resolution_hint``."""
    from pydrake.geometry import ProximityProperties, RoleAssign

    inspector = scene_graph.model_inspector()
    for geometry_id in plant.GetCollisionGeometriesForBody(plant.GetBodyByName("stylus")):
        props = ProximityProperties(inspector.GetProximityProperties(geometry_id))
        props.UpdateProperty("hydroelastic", "resolution_hint", hint)
        scene_graph.AssignRole(plant.get_source_id(), geometry_id, props, RoleAssign.kReplace)


def _no_limits(plant, arm) -> np.ndarray:
    """Stands in for ``_joint_speed_limits`` in the old station: no limit."""
    return np.full(6, np.inf)


def _never_clear(ik, plan) -> bool:
    """Stands in for ``stylus_clear`` in a setting that always travels via the safe height."""
    return False


def run_probes(setting: Setting, object_name: str, load_cell_noise: bool, targets) -> dict:
    """Station + camera system + controller probing ``targets`` in turn; times and results."""
    with contextlib.ExitStack() as stack:
        _patched(setting, stack)
        return _run_probes(setting, object_name, load_cell_noise, targets)


def _run_probes(setting: Setting, object_name: str, load_cell_noise: bool, targets) -> dict:
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    from hardprobe.perception import SegmentationConfig
    from hardprobe.probing.records import ProbeTarget
    from hardprobe.station.session import probe_controller_config
    from hardprobe.station.sim_station import make_sim_station, stop_rendering
    from hardprobe.systems.object_cloud_camera import ObjectCloudCamera
    from hardprobe.systems.probe_controller import ProbeController

    scenario = scenario_of(setting, object_name, load_cell_noise)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    builder = DiagramBuilder()
    station = builder.AddSystem(make_sim_station(scenario))
    camera = builder.AddSystem(
        ObjectCloudCamera(SegmentationConfig(camera_position=scenario.camera_position()))
    )
    controller = builder.AddSystem(
        ProbeController(probe_controller_config(scenario), protocol=protocol_of(setting))
    )
    builder.Connect(station.GetOutputPort("camera.point_cloud"), camera.get_input_port())
    builder.Connect(camera.get_output_port(), controller.GetInputPort("object_cloud"))
    for name in ("ur5e.position_measured", "stylus.force"):
        builder.Connect(station.GetOutputPort(name), controller.GetInputPort(name))
    builder.Connect(
        controller.GetOutputPort("ur5e.position"), station.GetInputPort("ur5e.position")
    )
    simulator = Simulator(builder.Build())
    context = simulator.get_mutable_context()
    controller_context = controller.GetMyMutableContextFromRoot(context)
    controller.GetInputPort("target").FixValue(controller_context, None)
    simulator.Initialize()
    simulator.AdvanceTo(0.02)
    if not setting.keep_renderer:
        stop_rendering(station, context)
    setup_wall = time.perf_counter() - wall0
    wall0, cpu0, robot0 = time.perf_counter(), time.process_time(), context.get_time()
    results = []
    status_port = controller.GetOutputPort("status")
    phase_cpu: dict[str, float] = {}
    for index, (point, direction, *logged) in enumerate(targets):
        if logged:
            std = logged[0]
        else:
            std = None if setting.surface_std is None else setting.surface_std[direction]
        target = ProbeTarget(
            index, 1 if direction == "z-" else 2, np.array(point), direction, surface_std=std
        )
        controller.GetInputPort("target").FixValue(controller_context, target)
        result = None
        while result is None or result.index != index:
            phase = _PHASE_OF_MODE.get(status_port.Eval(controller_context).mode, "idle")
            cpu = time.process_time()
            simulator.AdvanceTo(context.get_time() + CPU_CHUNK_S)
            phase_cpu[phase] = phase_cpu.get(phase, 0.0) + time.process_time() - cpu
            result = controller.last_result(controller_context)
        results.append(result)
    return {
        "setup_wall_s": setup_wall,
        "wall_s": time.perf_counter() - wall0,
        "cpu_s": time.process_time() - cpu0,
        "robot_s": context.get_time() - robot0,
        "phase_cpu_s": phase_cpu,
        "probes": [
            {
                "status": r.status,
                "reason": r.extra.get("reason", ""),
                "hardness_n_per_mm": float(r.hardness_n_per_mm),
                "displacement_mm": np.asarray(r.displacement_mm, dtype=float).tolist(),
                "force_n": np.asarray(r.force_n, dtype=float).tolist(),
                **{f"time_{p}_s": float(r.extra.get(f"time_{p}_s", 0.0)) for p in PHASES},
            }
            for r in results
        ],
    }


def run_session_setting(setting: Setting, args, folder: Path) -> dict:
    """The whole session (``hardprobe simulate``) under ``setting``; its times and probes."""
    from hardprobe.station import runner
    from hardprobe.station.runner import run_session
    from hardprobe.station.session import SessionConfig

    scenario = scenario_of(setting, args.object, args.load_cell_noise)
    config = SessionConfig(num1=args.num1, num2=args.num2, protocol=protocol_of(setting))
    cpu0 = time.process_time()
    with contextlib.ExitStack() as stack:
        if setting.keep_renderer:
            stack.enter_context(mock.patch.object(runner, "stop_rendering", _keep))
        _patched(setting, stack)
        run_session(scenario, config, folder, object_name=args.object, progress=False)
    cpu = time.process_time() - cpu0
    session = read_session(folder)
    records = sorted(read_probe_log(folder / "probes.jsonl"), key=lambda r: r["index"])
    return {
        "wall_s": session["wall_time_s"],
        "cpu_s": cpu,
        "robot_s": session["robot_time_s"],
        "probes": [
            {
                "status": r["status"],
                "target": r["target"],
                "direction": r["direction"],
                "surface_std": _logged_std(r, config.protocol),
                "hardness_n_per_mm": r["hardness_n_per_mm"]
                if r["hardness_n_per_mm"] is not None
                else math.nan,
                **{f"time_{p}_s": float(r.get(f"time_{p}_s") or 0.0) for p in PHASES},
            }
            for r in records
        ],
    }


def _logged_std(record: dict, protocol: ProbeProtocol) -> float:
    """A surface std (m) giving the slow zone the session's probe had (``approach_slow_mm``,
    :func:`hardprobe.probing.approach.slow_zone_mm`): 0 where it was the minimum."""
    slow_mm = float(record.get("approach_slow_mm") or protocol.approach_min_mm)
    extra_mm = slow_mm - protocol.approach_margin_mm
    if slow_mm <= protocol.approach_min_mm or extra_mm <= 0:
        return 0.0
    return 1e-3 * extra_mm / protocol.approach_sigmas


def same_targets(reference: dict) -> list:
    """The (point, direction, surface std) of each probe of a session run, in order."""
    return [(p["target"], p["direction"], p["surface_std"]) for p in reference["probes"]]


def _keep(station, root_context) -> None:
    """Stands in for ``stop_rendering`` in a setting that keeps the renderer (the old code)."""


def _hardness_differences(reference: list[dict], other: list[dict]) -> np.ndarray:
    """Relative hardness difference (other / reference - 1) per probe of ``other`` where both
    are ok: against the reference probe at the same target (to 0.1 mm) when the probes name
    their targets (sessions, whose order may differ), else the one at the same position."""
    if all("target" in p for p in (*reference, *other)):
        at = {tuple(np.round(p["target"], 4)): p for p in reference}
        pairs = [(at.get(tuple(np.round(p["target"], 4))), p) for p in other]
    else:
        pairs = list(zip(reference, other, strict=False))
    out = []
    for a, b in pairs:
        if a is None:
            out.append(math.nan)
            continue
        ka, kb = a["hardness_n_per_mm"], b["hardness_n_per_mm"]
        ok = a["status"] == b["status"] == "ok" and math.isfinite(ka) and math.isfinite(kb)
        out.append(kb / ka - 1.0 if ok else math.nan)
    return np.array(out)


def _machine() -> str:
    load = ", ".join(f"{v:.2f}" for v in os.getloadavg())
    return (
        f"{platform.platform()}, {os.cpu_count()} cores, python {platform.python_version()}; "
        f"load average (1, 5, 15 min) at the start: {load}"
    )


def print_table(names: list[str], runs: dict[str, dict], started_load: str) -> None:
    """The side-by-side table of ``runs`` (the first name is the reference)."""
    print(f"machine: {started_load}")
    print(
        f"command: {' '.join([Path(sys.executable).name, '-m', 'benchmarks.speed', *sys.argv[1:]])}"
    )
    if not any(a.startswith("--table-from") for a in sys.argv[1:]):
        print(f"load average at the end: {', '.join(f'{v:.2f}' for v in os.getloadavg())}")
    print()
    head = "| setting | wall s | CPU s | robot s | real-time factor | robot s / CPU s |"
    head += " CPU x vs first | probes ok | unreachable |"
    head += " robot s/probe | " + " | ".join(PHASES) + " | max abs hardness diff vs first |"
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    ref = runs[names[0]]
    for name in names:
        run = runs[name]
        probes = run["probes"]
        n = len(probes)
        ok = sum(p["status"] == "ok" for p in probes)
        unreachable = sum(p["status"] == "unreachable" for p in probes)
        phases = [np.mean([p[f"time_{ph}_s"] for p in probes]) for ph in PHASES]
        diff = _hardness_differences(ref["probes"], probes)
        finite = diff[np.isfinite(diff)]
        worst = f"{100 * np.max(np.abs(finite)):.2f} %" if finite.size else "-"
        print(
            f"| {name} | {run['wall_s']:.1f} | {run['cpu_s']:.1f} | {run['robot_s']:.1f} | "
            f"{run['robot_s'] / run['wall_s']:.2f} | {run['robot_s'] / run['cpu_s']:.2f} | "
            f"{ref['cpu_s'] / run['cpu_s']:.2f} | "
            f"{ok}/{n} | {unreachable} | {run['robot_s'] / n:.2f} | "
            + " | ".join(f"{v:.2f}" for v in phases)
            + f" | {worst} |"
        )
    if all("phase_cpu_s" in runs[name] for name in names):
        print_phase_cpu(names, runs)
    print()
    print("Per-probe hardness (N/mm) and its difference from the first setting:")
    print("| probe | " + " | ".join(names) + " |")
    print("|" + "---|" * (len(names) + 1))
    n = max(len(runs[name]["probes"]) for name in names)
    for i in range(n):
        cells = []
        for name in names:
            probes = runs[name]["probes"]
            if i >= len(probes):
                cells.append("-")
                continue
            p = probes[i]
            k = p["hardness_n_per_mm"]
            text = f"{k:.4f}" if math.isfinite(k) else f"{p['status']} {p.get('reason', '')}"
            if name != names[0] and i < len(ref["probes"]):
                same = ref["probes"] if "target" in p else [ref["probes"][i]]
                d = _hardness_differences(same, [p])[0]
                if math.isfinite(d):
                    text += f" ({100 * d:+.2f} %)"
            cells.append(text)
        print(f"| {i} | " + " | ".join(cells) + " |")


def print_phase_cpu(names: list[str], runs: dict[str, dict]) -> None:
    """CPU s and CPU s per robot s of each phase of ``probes`` runs (``idle``: the chunks that
    start between probes, where each probe is planned)."""
    print()
    print("CPU s by phase (CPU s per robot s of the phase in brackets):")
    print("| setting | " + " | ".join((*PHASES, "idle")) + " |")
    print("|" + "---|" * (len(PHASES) + 2))
    for name in names:
        run = runs[name]
        cells = []
        for phase in (*PHASES, "idle"):
            cpu = run["phase_cpu_s"].get(phase, 0.0)
            robot = sum(p[f"time_{phase}_s"] for p in run["probes"]) if phase != "idle" else 0.0
            cells.append(f"{cpu:.2f} ({cpu / robot:.2f})" if robot > 0 else f"{cpu:.2f}")
        print(f"| {name} | " + " | ".join(cells) + " |")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Old and new simulation settings side by side")
    parser.add_argument("mode", choices=("probes", "session"))
    parser.add_argument(
        "--settings",
        nargs="+",
        default=["old", "new"],
        choices=sorted(SETTINGS),
        help="settings to compare; the first is the reference of the hardness differences",
    )
    parser.add_argument("--object", default="raw_steak")
    parser.add_argument("--num1", type=int, default=10)
    parser.add_argument("--num2", type=int, default=30)
    parser.add_argument(
        "--probes", type=int, default=len(PROBE_TARGETS), help="probes: the first N targets"
    )
    parser.add_argument("--load-cell-noise", action="store_true", help="keep the load-cell noise")
    parser.add_argument(
        "--same-targets",
        action="store_true",
        help="session: then probe the first setting's session targets with every setting "
        "(station, camera and controller, no planner) and compare the hardness there",
    )
    parser.add_argument("--json", type=Path, help="also write the runs to this JSON file")
    parser.add_argument(
        "--table-from", type=Path, help="print the table of a --json file of an earlier run"
    )
    args = parser.parse_args(argv)
    if args.table_from is not None:
        saved = json.loads(args.table_from.read_text())
        print_table(list(saved["runs"]), saved["runs"], saved["machine"])
        return 0
    started = _machine()
    for name in args.settings:
        print(f"{name}: {SETTINGS[name].description}", flush=True)
    runs: dict[str, dict] = {}
    with tempfile.TemporaryDirectory(prefix="hardprobe-speed-") as tmp:
        for name in args.settings:
            t0 = time.perf_counter()
            if args.mode == "probes":
                runs[name] = run_probes(
                    SETTINGS[name], args.object, args.load_cell_noise, PROBE_TARGETS[: args.probes]
                )
            else:
                runs[name] = run_session_setting(SETTINGS[name], args, Path(tmp) / name)
            print(f"  {name} done in {time.perf_counter() - t0:.0f} s", flush=True)
        replays: dict[str, dict] = {}
        if args.mode == "session" and args.same_targets:
            targets = same_targets(runs[args.settings[0]])
            for name in args.settings:
                t0 = time.perf_counter()
                replays[name] = run_probes(
                    SETTINGS[name], args.object, args.load_cell_noise, targets
                )
                print(
                    f"  {name} at {args.settings[0]}'s targets done in "
                    f"{time.perf_counter() - t0:.0f} s",
                    flush=True,
                )
    print()
    print_table(args.settings, runs, started)
    if replays:
        print()
        print(
            f"The same {len(targets)} targets ({args.settings[0]}'s session, in its order) "
            "probed by each setting with the station, camera and controller (no planner):"
        )
        print()
        print_table(args.settings, replays, started)
    if args.json is not None:
        args.json.write_text(
            json.dumps({"machine": started, "runs": runs, "replays": replays}, indent=1)
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
