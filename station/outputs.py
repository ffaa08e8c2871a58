"""The files a session writes at its end, from the planner's state: ``probes.csv``,
``hardness_map.ply``, ``figure.png`` and ``summary.json`` (docs/design.md §8).

``summary.json``'s median probed hardness is over the usable probes
(:func:`hardprobe.probing.records.usable`), the same probes ``hardprobe compare`` uses; its
counts are over every probe of the session and its robot and wall times are the sums over its
``segments`` (the runs a resumed session was made of: :func:`hardprobe.station.resume.segment`;
a killed run counts to its last logged probe, and its wall time is unknown: 0). It also
records the ``versions`` (hardprobe, Drake, Python) and the effective ``scenario`` the outputs
were written with (a tagged YAML node as ``{"!Rpy": {...}}``).

A map point without a finite hardness keeps NaN in ``hardness_map.ply`` (never 0 N/mm): its
colour is mid-grey and its ``explored`` flag says whether a probe saw it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hardprobe.figures import plot_session_figure
from hardprobe.map_ply import write_hardness_map_ply
from hardprobe.probing.records import usable
from hardprobe.session_files import write_probes_csv, write_summary
from hardprobe.station.scenario import Scenario, scenario_yaml
from hardprobe.station.session import Session, SessionConfig
from hardprobe.systems.gp_planner import PlannerState
from hardprobe.versions import versions
from hardprobe.yaml_check import parse_yaml, plain_tree


def write_outputs(
    session: Session,
    context,
    out_dir: Path,
    records: list[dict],
    object_name: str,
    config: SessionConfig,
    segments: list[dict],
    scenario: Scenario | None = None,
) -> dict:
    """probes.csv, hardness_map.ply, figure.png and summary.json from the session's state in
    the root ``context`` and its ``segments`` (every run of the session, this one last:
    :func:`hardprobe.station.resume.segment`); returns the summary (with ``scenario``'s
    effective settings when given)."""
    planner = session.planner
    planner_context = planner.GetMyContextFromRoot(context)
    state: PlannerState = planner.planner_state(planner_context)
    write_probes_csv(records, out_dir / "probes.csv")
    statuses: dict[str, int] = {}
    for r in records:
        statuses[r["status"]] = statuses.get(r["status"], 0) + 1
    probed = [
        r["hardness_n_per_mm"]
        for r in records
        if usable(r["status"], r["contact_point"], r["hardness_n_per_mm"])
    ]
    summary = {
        "object": object_name,
        "num1": config.num1,
        "num2": config.num2,
        "strategy": config.strategy,
        "seed": config.seed,
        "probes": len(records),
        "statuses": statuses,
        "median_hardness_n_per_mm": float(np.median(probed)) if probed else None,
        "robot_time_s": sum(s["robot_time_s"] for s in segments),
        "wall_time_s": sum(s["wall_time_s"] or 0.0 for s in segments),
        "segments": segments,
        "raw_cloud_points": None if state.cloud is None else int(len(state.cloud)),
        "versions": versions(),
    }
    if scenario is not None:
        summary["scenario"] = plain_tree(parse_yaml(scenario_yaml(scenario), "scenario"))
    hardness_map = planner.GetOutputPort("hardness_map").Eval(planner_context)
    if hardness_map is not None:
        write_hardness_map_ply(
            out_dir / "hardness_map.ply",
            hardness_map.points,
            hardness_map.hardness,
            hardness_map.hardness_std,
            hardness_map.explored,
        )
        finite = hardness_map.hardness[np.isfinite(hardness_map.hardness)]
        summary["map_median_hardness_n_per_mm"] = float(np.median(finite)) if len(finite) else None
        plot_session_figure(
            out_dir / "figure.png",
            state.cloud,
            hardness_map,
            title=f"{object_name}: {len(records)} probes ({config.strategy}, seed {config.seed})",
        )
    write_summary(out_dir / "summary.json", summary)
    return summary
