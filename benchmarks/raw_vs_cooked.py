"""The paper's experiment: explore the raw and the cooked steak with the same settings, then
say which is harder and compare the measured ratio with the models' ideal-probe ratio.

The seed sets the planner's seed and the camera's and the load cell's noise. For each session
the ideal probe (``station/ideal_probe.py``, continuous plant, no noise) is
evaluated at the same targets and directions the session probed; the reference ratio is the
ratio of those medians, so both ratios weigh the same points.

Usage: ``python -m benchmarks.raw_vs_cooked [--num1 10 --num2 30 --seed 0 --out DIR]`` for one
seed (``python -m benchmarks.run --sessions N`` runs N seeds as sweep tasks); exits 1
when the acceptance of issue 6 is not met (``hardprobe compare`` says cooked is harder, and the
measured ratio is within 25 % of the ideal-probe ratio).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
from pathlib import Path

import numpy as np

from benchmarks.sweep import TIMING
from hardprobe.catalogue import resolve_object
from hardprobe.compare import compare_values, session_hardness
from hardprobe.session_files import read_probe_log
from hardprobe.station import load_scenario
from hardprobe.station.ideal_probe import IdealProbe
from hardprobe.station.runner import run_session
from hardprobe.station.session import SessionConfig

#: The two objects of the paper's experiment, A then B of the comparison.
OBJECTS = ("raw_steak", "cooked_steak")


def ideal_median(name: str, records: list[dict]) -> float:
    """Median ideal-probe hardness at the targets a session probed successfully (N/mm)."""
    scenario = load_scenario()
    scenario.object.name = str(resolve_object(name)[1])
    ideal = IdealProbe(scenario)
    values = []
    for r in records:
        if r["status"] != "ok":
            continue
        result = ideal.probe(np.asarray(r["target"]), r["direction"])
        if result.status == "ok":
            values.append(result.hardness_n_per_mm)
    return float(np.median(values))


def session_job(name: str, seed: int, num1: int, num2: int, out: Path) -> dict:
    """One simulated session of ``name`` in ``out/name`` (the seed sets the planner's seed and
    the camera's and the load cell's noise): its usable probe hardness values (N/mm), the GP
    map's median, the ideal probe's median at its targets, and its times (under ``TIMING``:
    they depend on the machine)."""
    folder = Path(out) / name
    scenario = load_scenario()
    scenario.object.name = str(resolve_object(name)[1])
    scenario.depth_noise.seed = scenario.load_cell.seed = seed
    config = SessionConfig(num1=num1, num2=num2, seed=seed)
    outcome = run_session(scenario, config, folder, object_name=name, progress=False)
    _, values, map_median = session_hardness(folder)
    return {
        "object": name,
        "seed": seed,
        "probes": len(outcome.records),
        "hardness": values.tolist(),
        "map_median": map_median,
        "ideal_median": ideal_median(name, read_probe_log(folder / "probes.jsonl")),
        TIMING: {"wall_s": outcome.wall_time, "robot_s": outcome.sim_time},
    }


def pair_report(raw: dict, cooked: dict) -> dict:
    """The comparison of one seed's raw and cooked sessions (:func:`session_job` results):
    the measured cooked/raw median ratio with its bootstrap interval, the ideal probe's ratio
    at the same targets and the verdict."""
    comparison = compare_values(
        raw["object"],
        np.asarray(raw["hardness"]),
        cooked["object"],
        np.asarray(cooked["hardness"]),
        (raw["map_median"], cooked["map_median"]),
    )
    ratio, low, high = comparison.ratio, comparison.ratio_low, comparison.ratio_high
    reference = cooked["ideal_median"] / raw["ideal_median"]
    report = {
        "seed": raw["seed"],
        "num_probes": [raw["probes"], cooked["probes"]],
        "measured_ratio": ratio,
        "measured_interval": [low, high],
        "ideal_ratio": reference,
        "ideal_median_raw": raw["ideal_median"],
        "ideal_median_cooked": cooked["ideal_median"],
        "relative_difference": ratio / reference - 1.0,
        "verdict": comparison.verdict,
        "cooked_is_harder": low > 1.0,
    }
    report["within_25_percent"] = abs(report["relative_difference"]) <= 0.25
    return report


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num1", type=int, default=10)
    parser.add_argument("--num2", type=int, default=30)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("results/raw_vs_cooked"))
    args = parser.parse_args(argv)
    jobs = {}
    for name in OBJECTS:
        jobs[name] = session_job(name, args.seed, args.num1, args.num2, args.out)
        print(f"{name}: {jobs[name]['probes']} probes, {jobs[name][TIMING]['wall_s']:.0f} s wall")
    report = {
        "machine": f"{platform.platform()}, {os.cpu_count()} cores",
        "command": " ".join([Path(sys.argv[0]).name, *(argv or sys.argv[1:])]),
        "num1": args.num1,
        "num2": args.num2,
        **pair_report(*(jobs[name] for name in OBJECTS)),
    }
    (args.out / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    low, high = report["measured_interval"]
    print(f"machine: {report['machine']}")
    print(f"command: {report['command']}")
    print(
        f"measured cooked/raw median ratio {report['measured_ratio']:.3f} "
        f"(interval {low:.3f}-{high:.3f})"
    )
    print(
        f"ideal-probe ratio at the same targets {report['ideal_ratio']:.3f}; "
        f"difference {100 * report['relative_difference']:+.1f} %"
    )
    print(report["verdict"])
    passed = report["cooked_is_harder"] and report["within_25_percent"]
    print(
        "acceptance (cooked harder, ratio within 25 % of the ideal): "
        + ("met" if passed else "NOT met")
    )
    return 0 if passed else 1


if __name__ == "__main__":
    sys.exit(main())
