"""The benchmark harness (issue 8): map accuracy per probe, geometry, speed, raw vs cooked.

Usage::

    python -m benchmarks.run --quick                  # < 15 min on 2 cores
    python -m benchmarks.run --full                   # hours: every object, 20 seeds
    python -m benchmarks.run --quick --session results/raw_steak-... --rvc results/raw_vs_cooked
    python -m benchmarks.run --quick --raster ../shared/data/gpas_dense_grid.csv

1. Accuracy: for each object and seed, every strategy explores the object's camera cloud with
   the ideal probe as its oracle (:mod:`benchmarks.exploration`; the arm is not simulated)
   and is scored after each probe at the ideal-probe ground truth on the model's true surface
   (:mod:`benchmarks.truth`, cached under ``benchmarks/cache``).
2. Geometry: the raw cloud, GP1 before probes and after phase 1, and the refined cloud at the
   end, against the model's true surface (same runs).
3. Speed: a session folder's wall/robot times and phase times (``--session``), the planner
   step time measured in the accuracy runs, and a fitted robot-time estimate per strategy.
4. Raw vs cooked: ``benchmarks/raw_vs_cooked.py`` reports (``--rvc``), else skipped.
5. Real data (``--raster PATH``): the planner on a dense raster palpation CSV, each target
   answered by the nearest real probe (:mod:`benchmarks.raster`), every strategy of
   ``STRATEGIES`` (it is cheap), the run's seeds, 5 + 35 probes, edge inset 0.

Writes ``<out>/{run,accuracy,geometry,speed,raw_vs_cooked}.json``, ``<out>/accuracy_<object>.png``
and the Markdown report (default ``BENCHMARKS.md`` at the repository root), and prints the
tables. Presets fix every setting for all objects alike; nothing is tuned per object.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import multiprocessing
import os
import platform
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np
import scipy
import sklearn

from benchmarks import report
from benchmarks.exploration import Job, run_job
from benchmarks.raster import raster_section
from benchmarks.speed import estimated_robot_time, read_session
from benchmarks.summary import curves, geometry_summary, headline, material_headline
from benchmarks.truth import EvaluationSet, evaluation_set
from hardprobe.catalogue import CATALOGUE
from hardprobe.planning import STRATEGIES
from hardprobe.probing.protocol import ProbeProtocol

ROOT = Path(__file__).resolve().parent.parent
#: Settings of the two presets; command-line options override them.
PRESETS = {
    "quick": {
        "objects": list(CATALOGUE),
        "seeds": 5,
        "num1": 10,
        "num2": 30,
        "spacing": 0.006,
    },
    "full": {
        "objects": list(CATALOGUE),
        "seeds": 20,
        "num1": 10,
        "num2": 30,
        "spacing": 0.003,
    },
}


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.run", description=__doc__)
    preset = parser.add_mutually_exclusive_group(required=True)
    preset.add_argument("--quick", action="store_true", help="every object, 5 seeds")
    preset.add_argument("--full", action="store_true", help="every object, 20 seeds (hours)")
    parser.add_argument("--objects", nargs="+", help="catalogue names (preset's)")
    parser.add_argument("--strategies", nargs="+", default=list(STRATEGIES), choices=STRATEGIES)
    parser.add_argument("--seeds", type=int, help="seeds 0..N-1 (preset's)")
    parser.add_argument("--num1", type=int, help="GP1 probes (10)")
    parser.add_argument("--num2", type=int, help="GP2 probes (30)")
    parser.add_argument("--spacing", type=float, help="evaluation-set spacing (m)")
    parser.add_argument(
        "--max-eval-points", type=int, help="keep a seeded random subset of the evaluation set"
    )
    parser.add_argument("--session", type=Path, help="a `hardprobe simulate` session folder")
    parser.add_argument("--rvc", type=Path, nargs="+", default=[], help="raw_vs_cooked folders")
    parser.add_argument("--raster", type=Path, help="a dense raster CSV (x_m,y_m,reading)")
    parser.add_argument("--raster-num1", type=int, default=5, help="raster GP1 probes (5)")
    parser.add_argument("--raster-num2", type=int, default=35, help="raster GP2 probes (35)")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="processes")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    parser.add_argument("--cache", type=Path, default=ROOT / "benchmarks" / "cache")
    parser.add_argument("--markdown", type=Path, default=ROOT / "BENCHMARKS.md")
    parser.add_argument(
        "--report-only",
        action="store_true",
        help="rewrite the report from the JSON in --out, re-reading --session and --rvc",
    )
    args = parser.parse_args(argv)
    settings = dict(PRESETS["quick" if args.quick else "full"])
    for key in ("objects", "seeds", "num1", "num2", "spacing"):
        if getattr(args, key) is not None:
            settings[key] = getattr(args, key)
    unknown = [o for o in settings["objects"] if o not in CATALOGUE]
    if unknown:
        parser.error(f"unknown objects {unknown}; the catalogue has {list(CATALOGUE)}")
    if settings["seeds"] < 1 or settings["num1"] < 0 or settings["num2"] < 0:
        parser.error("--seeds must be >= 1 and --num1/--num2 >= 0")
    if settings["num1"] + settings["num2"] < 1:
        parser.error("--num1 + --num2 must be at least 1")
    if not settings["spacing"] > 0 or args.jobs < 1:
        parser.error("--spacing must be > 0 and --jobs >= 1")
    if args.session is not None and not (args.session / "summary.json").is_file():
        parser.error(f"--session {args.session}: no summary.json there")
    if args.raster is not None and not args.raster.is_file():
        parser.error(f"--raster {args.raster}: no such file")
    for folder in args.rvc:
        if not (folder / "report.json").is_file():
            parser.error(f"--rvc {folder}: no report.json there")
    args.settings = settings
    return args


def machine() -> str:
    return (
        f"{platform.platform()}, {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} cores; python {platform.python_version()}, numpy {np.__version__}, "
        f"scipy {scipy.__version__}, scikit-learn {sklearn.__version__}"
    )


def _truth(name: str, settings: dict, cache: Path, max_points: int | None) -> EvaluationSet:
    return evaluation_set(name, settings["spacing"], cache, max_points=max_points)


def _run_job(job_and_truth: tuple[Job, EvaluationSet]) -> dict:
    return run_job(*job_and_truth)


def compute(args: argparse.Namespace) -> tuple[dict[str, EvaluationSet], list[dict]]:
    """The evaluation sets and the job records, in ``args.jobs`` processes."""
    settings = args.settings
    names, seeds = settings["objects"], list(range(settings["seeds"]))
    jobs = [
        Job(n, s, tuple(args.strategies), settings["num1"], settings["num2"], args.cache)
        for n in names
        for s in seeds
    ]
    if args.jobs == 1:
        truths = {n: _truth(n, settings, args.cache, args.max_eval_points) for n in names}
        return truths, [run_job(j, truths[j.object_name]) for j in jobs]
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(args.jobs, mp_context=context) as pool:
        futures = {
            n: pool.submit(_truth, n, settings, args.cache, args.max_eval_points) for n in names
        }
        truths = {n: f.result() for n, f in futures.items()}
        # Largest evaluation sets (the bigger objects) first, so no long job runs alone last.
        order = sorted(jobs, key=lambda j: -len(truths[j.object_name]))
        futures = {j: pool.submit(_run_job, (j, truths[j.object_name])) for j in order}
        for i, future in enumerate(as_completed(futures.values())):
            record = future.result()
            print(
                f"[{i + 1}/{len(jobs)}] {record['object']} seed {record['seed']}: "
                f"{record['job_wall_s']:.0f} s",
                flush=True,
            )
        records = [futures[j].result() for j in jobs]
    return truths, records


def speed_section(args, records: list[dict], accuracy: dict) -> dict:
    """Section 3: the session's times, planner step times, robot-time estimates."""
    out: dict = {"strategies": list(args.strategies), "planner_step": {}}
    for name in args.settings["objects"]:
        rows = [r for r in records if r["object"] == name]
        entry: dict = {"cloud_points": int(np.median([r["cloud_points"] for r in rows]))}
        for s in args.strategies:
            steps = np.concatenate([r["strategies"][s]["step_s"] for r in rows])
            entry[s] = {
                "median_s": float(np.median(steps)),
                "p95_s": float(np.percentile(steps, 95)),
            }
        entry["setup_s_median"] = float(np.median([r["planner_setup_s"] for r in rows]))
        out["planner_step"][name] = entry
    if args.session is None:
        out["session"] = None
        out["note"] = "pass --session DIR, a `hardprobe simulate` folder"
        return out
    session = read_session(args.session)
    out["session"] = session
    model = session["travel_model"]
    if model is None:
        out["note"] = "the session has too few probes to fit a travel model"
        return out
    estimate: dict = {"model": model, "objects": {}}
    for name in args.settings["objects"]:
        rows = [r for r in records if r["object"] == name]
        estimate["objects"][name] = {
            s: {
                "robot_time_s": float(
                    np.mean(
                        [estimated_robot_time(model, r["strategies"][s]["targets"]) for r in rows]
                    )
                ),
                "final_nrmse": accuracy["curves"][name][s]["nrmse_mean"][-1],
            }
            for s in args.strategies
        }
    out["robot_time_estimate"] = estimate
    return out


def raw_vs_cooked_section(args, truths: dict[str, EvaluationSet]) -> dict:
    """Section 4: the given raw_vs_cooked reports and the evaluation sets' ideal ratio."""
    reports = []
    for folder in args.rvc:
        data = json.loads((folder / "report.json").read_text())
        reports.append({"folder": str(folder), **data})
    out: dict = {"reports": reports}
    if not reports:
        out["note"] = "no --rvc DIR given (run benchmarks/raw_vs_cooked.py first)"
    if {"raw_steak", "cooked_steak"} <= truths.keys():
        raw, cooked = truths["raw_steak"].hardness, truths["cooked_steak"].hardness
        out["evaluation_set_ratio"] = float(np.median(cooked) / np.median(raw))
    else:
        out["evaluation_set_ratio"] = None
    return out


def _clean(value):
    """JSON-safe: NaN/inf become null, numpy scalars become Python numbers."""
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def compute_sections(args: argparse.Namespace, run: dict) -> dict:
    """Runs the benchmark; the JSON-ready sections keyed by file name."""
    raster = None
    if args.raster is not None:
        print(
            f"raster {args.raster}: {len(STRATEGIES)} strategies x {args.settings['seeds']} seeds",
            flush=True,
        )
        raster = raster_section(
            args.raster,
            list(STRATEGIES),
            args.settings["seeds"],
            args.raster_num1,
            args.raster_num2,
        )
    truths, records = compute(args)
    names, strategies = args.settings["objects"], list(args.strategies)
    accuracy = {
        "objects": names,
        "strategies": strategies,
        "seeds": list(range(args.settings["seeds"])),
        "settings": args.settings,
        "evaluation_points": {n: len(truths[n]) for n in names},
        "evaluation_top_points": {n: int(np.count_nonzero(truths[n].top)) for n in names},
        "true_hardness_range": {
            n: [float(truths[n].hardness.min()), float(truths[n].hardness.max())] for n in names
        },
        "curves": {n: {s: curves(records, n, s) for s in strategies} for n in names},
        "headline": {n: headline(records, n, strategies) for n in names},
        "material": {n: material_headline(records, n, strategies) for n in names},
        "edge_inset_m": ProbeProtocol().edge_inset_m,
        "bands": {n: _bands(records, n) for n in names},
        "records": records,
    }
    return {
        "run": run,
        "accuracy": accuracy,
        "geometry": {"objects": {n: geometry_summary(records, n, strategies) for n in names}},
        "speed": speed_section(args, records, accuracy),
        "raw_vs_cooked": raw_vs_cooked_section(args, truths),
        "raster": raster,
    }


def _bands(records: list[dict], name: str) -> dict:
    """Evaluation points per band and material points per region of one object."""
    record = next(r for r in records if r["object"] == name)
    bands = record["bands"]
    return {
        "material": bands["material"],
        "edge": bands["edge"],
        "seam": bands["seam"],
        "region_points": bands.get("region_points", {}),
    }


def reload_sections(args: argparse.Namespace, command: str) -> dict:
    """``--report-only``: the sections of the run in ``args.out``, with sections 3 and 4
    re-read from ``--session`` and ``--rvc`` (nothing is recomputed)."""
    sections = {}
    raster_path = args.out / "raster.json"
    sections["raster"] = json.loads(raster_path.read_text()) if raster_path.is_file() else None
    for key in ("run", "accuracy", "geometry", "speed", "raw_vs_cooked"):
        path = args.out / f"{key}.json"
        if not path.is_file():
            raise SystemExit(f"--report-only: {path} is missing; run the benchmark first")
        sections[key] = json.loads(path.read_text())
    accuracy = sections["accuracy"]
    args.settings, args.strategies = accuracy["settings"], accuracy["strategies"]
    sections["speed"] = speed_section(args, accuracy["records"], accuracy)
    ratio = sections["raw_vs_cooked"].get("evaluation_set_ratio")
    sections["raw_vs_cooked"] = {**raw_vs_cooked_section(args, {}), "evaluation_set_ratio": ratio}
    sections["run"]["report_command"] = command
    return sections


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    start = time.perf_counter()
    command = " ".join(["python -m benchmarks.run", *(sys.argv[1:] if argv is None else argv)])
    if args.report_only:
        sections = reload_sections(args, command)
        run = sections["run"]
    else:
        run = {
            "machine": machine(),
            "command": command,
            "date": dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M"),
            "settings": args.settings,
            "strategies": list(args.strategies),
            "jobs": args.jobs,
        }
        print(f"machine: {run['machine']}\ncommand: {command}", flush=True)
        sections = compute_sections(args, run)
    args.out.mkdir(parents=True, exist_ok=True)
    for name in sections["accuracy"]["objects"]:
        report.plot_accuracy(sections["accuracy"], name, args.out / f"accuracy_{name}.png", run)
    if not args.report_only:
        run["wall_time_s"] = time.perf_counter() - start
    for key, data in sections.items():
        (args.out / f"{key}.json").write_text(json.dumps(_clean(data), indent=1) + "\n")
    figures = Path(os.path.relpath(args.out.resolve(), args.markdown.resolve().parent))
    text = report.markdown(
        run,
        sections["accuracy"],
        sections["geometry"],
        sections["speed"],
        sections["raw_vs_cooked"],
        figures,
        sections.get("raster"),
        screening.read_text() if (screening := args.out / "screening.md").is_file() else None,
    )
    args.markdown.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
