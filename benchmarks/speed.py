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
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from hardprobe.session_files import read_probe_log

#: Phases in the order the controller runs them.
PHASES = ("travel", "tare", "approach", "press", "retract")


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
