"""The benchmark harness (issue 8): map accuracy per probe, geometry, speed, raw vs cooked.

Usage::

    python -m benchmarks.run --quick                  # < 15 min on 2 cores
    python -m benchmarks.run --full                   # hours: every object, 20 seeds
    python -m benchmarks.run --quick --session results/raw_steak-... --sessions 3
    python -m benchmarks.run --full --address head-node:6379  # the same sweep on a Ray cluster
    python -m benchmarks.run --quick --raster ../shared/data/gpas_dense_grid.csv

1. Accuracy: for each object and seed, every strategy explores the object's camera cloud with
   the ideal probe as its oracle (:mod:`benchmarks.exploration`; the arm is not simulated)
   and is scored after each probe at the ideal-probe ground truth on the model's true surface
   (:mod:`benchmarks.truth`, cached under ``benchmarks/cache``).
2. Geometry: the raw cloud, GP1 before probes and after phase 1, and the refined cloud at the
   end, against the model's true surface (same runs).
3. Speed: a session folder's wall/robot times and phase times (``--session``), the planner
   step time measured in the accuracy runs, and a fitted robot-time estimate per strategy.
4. Raw vs cooked (``--sessions N``): simulated sessions (the arm, hydroelastic contact) of the
   raw and the cooked steak for seeds 0..N-1, each seed's measured cooked/raw ratio against the
   ideal probe's at the same targets (:mod:`benchmarks.raw_vs_cooked`); else skipped.

Every exploration (object x seed x strategy), truth set and simulated session is an
independent task of :mod:`benchmarks.sweep`: a local Ray with one worker per core by default,
``--address HOST:PORT`` for a running cluster, ``--workers N`` to cap it, local processes when
Ray is not installed. Each result is kept in ``<out>/jobs/<code>-<settings>/`` as it arrives;
the same command after an interruption or a failed job runs only what is missing.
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
import os
import platform
import shutil
import sys
import time
from pathlib import Path

import numpy as np
import scipy
import sklearn

from benchmarks import raw_vs_cooked, report, sweep
from benchmarks.exploration import Job, run_job
from benchmarks.raster import raster_section
from benchmarks.speed import estimated_robot_time, read_session
from benchmarks.summary import curves, geometry_summary, headline, material_headline
from benchmarks.truth import EvaluationSet, evaluation_set
from hardprobe.catalogue import CATALOGUE
from hardprobe.planning import STRATEGIES
from hardprobe.probing.protocol import ProbeProtocol

ROOT = Path(__file__).resolve().parent.parent
#: The folders whose files a result depends on (:func:`job_folder`).
CODE_FOLDERS = ("core", "models", "systems", "station", "benchmarks")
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
    parser.add_argument(
        "--sessions",
        type=int,
        default=0,
        help="simulated raw and cooked steak sessions for seeds 0..N-1 (section 4; 0: skip)",
    )
    parser.add_argument("--raster", type=Path, help="a dense raster CSV (x_m,y_m,reading)")
    parser.add_argument("--raster-num1", type=int, default=5, help="raster GP1 probes (5)")
    parser.add_argument("--raster-num2", type=int, default=35, help="raster GP2 probes (35)")
    parser.add_argument(
        "--workers",
        type=int,
        help="jobs at once (default: every core here, or every CPU of the --address cluster)",
    )
    parser.add_argument(
        "--address", help="HOST:PORT of a running Ray cluster to send the jobs to (ray start)"
    )
    parser.add_argument(
        "--backend",
        choices=("auto", "ray", "processes"),
        default="auto",
        help="auto (default): Ray when installed, else local processes",
    )
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    parser.add_argument("--cache", type=Path, default=ROOT / "benchmarks" / "cache")
    parser.add_argument("--markdown", type=Path, default=ROOT / "BENCHMARKS.md")
    parser.add_argument(
        "--report-only",
        action="store_true",
        help="rewrite the report from the JSON in --out, re-reading --session",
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
    if not settings["spacing"] > 0:
        parser.error("--spacing must be > 0")
    if args.workers is not None and args.workers < 1:
        parser.error(f"--workers must be >= 1, got {args.workers}")
    if args.address is not None and args.backend == "processes":
        parser.error("--address needs the Ray backend (--backend ray or auto)")
    if args.session is not None and not (args.session / "summary.json").is_file():
        parser.error(f"--session {args.session}: no summary.json there")
    if args.raster is not None and not args.raster.is_file():
        parser.error(f"--raster {args.raster}: no such file")
    if args.sessions < 0:
        parser.error(f"--sessions must be >= 0, got {args.sessions}")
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


def explore(job: Job, truth: EvaluationSet) -> dict:
    """One exploration task (one object, seed and strategy): its record, with the
    run-dependent times under ``sweep.TIMING``."""
    record = run_job(job, truth)
    (strategy,) = job.strategies
    timing = {k: record.pop(k) for k in ("cloud_time_s", "planner_setup_s", "job_wall_s")}
    timing["step_s"] = record["strategies"][strategy].pop("step_s")
    return {**record, sweep.TIMING: timing}


def session(name: str, seed: int, num1: int, num2: int, folder: Path) -> dict:
    """One simulated-session task: :func:`benchmarks.raw_vs_cooked.session_job` in a fresh
    ``folder/name`` (what an interrupted try left there is discarded)."""
    shutil.rmtree(Path(folder) / name, ignore_errors=True)
    return raw_vs_cooked.session_job(name, seed, num1, num2, folder)


def job_folder(args: argparse.Namespace) -> Path:
    """Where the exploration results of these settings and this code are kept: a re-run of
    the same command finds them; other settings or an edited source file use a new folder."""
    keys = ("num1", "num2", "spacing")
    params = {k: args.settings[k] for k in keys} | {"max_eval_points": args.max_eval_points}
    code = sweep.code_digest(ROOT, CODE_FOLDERS)
    return args.out / "jobs" / f"{code}-{sweep.digest(params)}"


def merge_records(results: dict[tuple[str, int, str], dict], names, seeds, strategies):
    """The per-(object, seed) records of :func:`benchmarks.exploration.run_job`'s shape from
    the per-strategy results, in a fixed order (objects, then seeds)."""
    records = []
    for name in names:
        for seed in seeds:
            parts = [results[name, seed, s] for s in strategies]
            record = {k: v for k, v in parts[0].items() if k not in ("strategies", sweep.TIMING)}
            record["strategies"] = {}
            for s, part in zip(strategies, parts, strict=True):
                timing = part[sweep.TIMING]
                record["strategies"][s] = {**part["strategies"][s], "step_s": timing["step_s"]}
            record["planner_setup_s"] = float(
                np.median([p[sweep.TIMING]["planner_setup_s"] for p in parts])
            )
            record["job_wall_s"] = float(sum(p[sweep.TIMING]["job_wall_s"] for p in parts))
            records.append(record)
    return records


class SweepError(Exception):
    """Some tasks of a sweep failed (the others' results are kept)."""

    def __init__(self, failed: dict[str, str], folder: Path | None) -> None:
        lines = [f"{len(failed)} jobs failed:"] + [f"  {k}: {e}" for k, e in failed.items()]
        if folder is not None:
            lines.append(f"the finished jobs are kept in {folder}; the same command retries")
        super().__init__("\n".join(lines))


def compute(
    args: argparse.Namespace, run: dict
) -> tuple[dict[str, EvaluationSet], list[dict], list[dict]]:
    """The evaluation sets, the job records and the raw-vs-cooked reports (one per session
    seed). Every (object, seed, strategy) exploration and every simulated session is an
    independent task (:mod:`benchmarks.sweep`) on the backend the arguments choose, the
    results kept in :func:`job_folder`, so an interrupted sweep resumes. Records the backend
    and its worker count in ``run``."""
    settings = args.settings
    names, seeds = settings["objects"], list(range(settings["seeds"]))
    folder = job_folder(args)
    print(f"results of each job: {folder}", flush=True)
    backend = sweep.open_backend(args.backend, args.workers, args.address)
    run["backend"], run["workers"] = backend.name, backend.workers
    try:
        truth_tasks = [
            sweep.Task(f"truth-{n}", _truth, (n, settings, args.cache, args.max_eval_points))
            for n in names
        ]
        outcome = sweep.run_tasks(truth_tasks, backend, desc="truth sets")
        if outcome.failed:
            raise SweepError(outcome.failed, None)
        truths = dict(zip(names, outcome.results, strict=True))
        shared = {n: backend.share(truths[n]) for n in names}
        params = [(n, seed, s) for n in names for seed in seeds for s in args.strategies]
        pairs = [(name, seed) for seed in range(args.sessions) for name in raw_vs_cooked.OBJECTS]
        # The longest first (sessions, then the bigger objects), so none runs alone at the end.
        params.sort(key=lambda p: -len(truths[p[0]]))
        tasks = [
            sweep.Task(
                f"session-{name}-seed{seed:02d}",
                session,
                (name, seed, settings["num1"], settings["num2"], folder / f"seed{seed:02d}"),
            )
            for name, seed in pairs
        ] + [
            sweep.Task(
                f"{n}-seed{seed:02d}-{s}",
                explore,
                (Job(n, seed, (s,), settings["num1"], settings["num2"], args.cache), shared[n]),
            )
            for n, seed, s in params
        ]
        outcome = sweep.run_tasks(tasks, backend, sweep.ResultStore(folder), desc="jobs")
    finally:
        backend.close()
    if outcome.failed:
        raise SweepError(outcome.failed, folder)
    done = dict(zip(pairs, outcome.results[: len(pairs)], strict=True))
    results = dict(zip(params, outcome.results[len(pairs) :], strict=True))
    reports = [
        raw_vs_cooked.pair_report(*(done[name, seed] for name in raw_vs_cooked.OBJECTS))
        for seed in range(args.sessions)
    ]
    return truths, merge_records(results, names, seeds, list(args.strategies)), reports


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


def raw_vs_cooked_section(reports: list[dict], truths: dict[str, EvaluationSet]) -> dict:
    """Section 4: one report per seed's raw and cooked sessions and the evaluation sets'
    ideal ratio."""
    out: dict = {"reports": reports}
    if not reports:
        out["note"] = "pass --sessions N for N seeds of simulated raw and cooked sessions"
    if {"raw_steak", "cooked_steak"} <= truths.keys():
        raw, cooked = truths["raw_steak"].hardness, truths["cooked_steak"].hardness
        out["evaluation_set_ratio"] = float(np.median(cooked) / np.median(raw))
    else:
        out["evaluation_set_ratio"] = None
    return out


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
    truths, records, sessions = compute(args, run)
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
        "raw_vs_cooked": raw_vs_cooked_section(sessions, truths),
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
    """``--report-only``: the sections of the run in ``args.out``, with section 3 re-read
    from ``--session`` (nothing is recomputed)."""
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
            "address": args.address,
        }
        print(f"machine: {run['machine']}\ncommand: {command}", flush=True)
        try:
            sections = compute_sections(args, run)
        except SweepError as failed:
            print(failed, file=sys.stderr)
            return 1
        except KeyboardInterrupt:
            print(
                f"interrupted: the finished jobs are kept in {job_folder(args)}; "
                "the same command goes on from them",
                file=sys.stderr,
            )
            return 130
    args.out.mkdir(parents=True, exist_ok=True)
    for name in sections["accuracy"]["objects"]:
        report.plot_accuracy(sections["accuracy"], name, args.out / f"accuracy_{name}.png", run)
    if not args.report_only:
        run["wall_time_s"] = time.perf_counter() - start
    for key, data in sections.items():
        (args.out / f"{key}.json").write_text(json.dumps(sweep.json_safe(data), indent=1) + "\n")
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
