"""The paper's experiment: explore the raw and the cooked steak with the same settings, then
say which is harder and compare the measured ratio with the models' ideal-probe ratio.

The seed sets the planner's seed and the camera's and the load cell's noise. For each session
the ideal probe (``station/ideal_probe.py``, continuous plant, no noise) is
evaluated at the same targets and directions the session probed; the reference ratio is the
ratio of those medians, so both ratios weigh the same points.

Usage: ``python benchmarks/raw_vs_cooked.py [--num1 10 --num2 30 --seed 0 --out DIR]``; exits 1
when the acceptance of issue 6 is not met (``hardprobe compare`` says cooked is harder, and the
measured ratio is within 25 % of the ideal-probe ratio).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from hardprobe.catalogue import resolve_object
from hardprobe.compare import compare_sessions
from hardprobe.session_files import read_probe_log
from hardprobe.station import load_scenario
from hardprobe.station.ideal_probe import IdealProbe
from hardprobe.station.runner import run_session
from hardprobe.station.session import SessionConfig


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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num1", type=int, default=10)
    parser.add_argument("--num2", type=int, default=30)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("results/raw_vs_cooked"))
    args = parser.parse_args(argv)
    config = SessionConfig(num1=args.num1, num2=args.num2, seed=args.seed)
    folders, ideal = {}, {}
    for name in ("raw_steak", "cooked_steak"):
        folder = args.out / name
        scenario = load_scenario()
        scenario.object.name = str(resolve_object(name)[1])
        scenario.depth_noise.seed = scenario.load_cell.seed = args.seed
        t0 = time.perf_counter()
        outcome = run_session(scenario, config, folder, object_name=name, progress=False)
        print(f"{name}: {len(outcome.records)} probes, {time.perf_counter() - t0:.0f} s wall")
        folders[name] = folder
        ideal[name] = ideal_median(name, read_probe_log(folder / "probes.jsonl"))
    comparison = compare_sessions(folders["raw_steak"], folders["cooked_steak"])
    reference = ideal["cooked_steak"] / ideal["raw_steak"]
    report = {
        "machine": f"{platform.platform()}, {os.cpu_count()} cores",
        "command": " ".join([Path(sys.argv[0]).name, *(argv or sys.argv[1:])]),
        "num1": args.num1,
        "num2": args.num2,
        "seed": args.seed,
        "measured_ratio": comparison.ratio,
        "measured_interval": [comparison.ratio_low, comparison.ratio_high],
        "ideal_ratio": reference,
        "ideal_median_raw": ideal["raw_steak"],
        "ideal_median_cooked": ideal["cooked_steak"],
        "relative_difference": comparison.ratio / reference - 1.0,
        "verdict": comparison.verdict,
        "cooked_is_harder": comparison.ratio_low > 1.0,
    }
    report["within_25_percent"] = abs(report["relative_difference"]) <= 0.25
    (args.out / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    print(f"machine: {report['machine']}")
    print(f"command: {report['command']}")
    print(
        f"measured cooked/raw median ratio {comparison.ratio:.3f} "
        f"(interval {comparison.ratio_low:.3f}-{comparison.ratio_high:.3f})"
    )
    print(
        f"ideal-probe ratio at the same targets {reference:.3f}; "
        f"difference {100 * report['relative_difference']:+.1f} %"
    )
    print(comparison.verdict)
    passed = report["cooked_is_harder"] and report["within_25_percent"]
    print(
        "acceptance (cooked harder, ratio within 25 % of the ideal): "
        + ("met" if passed else "NOT met")
    )
    return 0 if passed else 1


if __name__ == "__main__":
    sys.exit(main())
