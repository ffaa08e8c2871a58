"""A quick score of GP2's model and the strategies on every object, for iterating (issue 12).

Runs :func:`benchmarks.exploration.run_job` (the ideal probe as oracle, the cached camera
clouds and evaluation sets of ``benchmarks/cache``) for a few seeds, one process, and prints
the material NRMSE after 20 and 40 probes, its ratio to ``random``'s, the probes to reach
``random``'s final error and, on the phantom, the localisation; with ``--raster`` the real
raster's NRMSE too. ``--option KEY=VALUE`` passes planner options (e.g.
``hardness_kernel=matern52``) to every planner, so two models compare on the same clouds.

Usage (measured: 40-190 s per object and seed with two to five strategies, load 7-14)::

    nice -n 10 python -m benchmarks.iterate --seeds 2 --strategies paper random hybrid \\
        > /tmp/iterate.log 2>&1 &
"""

from __future__ import annotations

import argparse
import ast
import datetime as dt
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.exploration import Job, run_job
from benchmarks.raster import raster_section
from benchmarks.summary import material_headline
from benchmarks.truth import evaluation_set
from hardprobe.catalogue import CATALOGUE
from hardprobe.planning import STRATEGIES

ROOT = Path(__file__).resolve().parent.parent


def _option(text: str) -> tuple[str, object]:
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"--option {text!r}: expected KEY=VALUE")
    try:
        return key, ast.literal_eval(value)
    except (ValueError, SyntaxError):
        return key, value


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.iterate", description=__doc__)
    parser.add_argument("--objects", nargs="+", default=list(CATALOGUE), choices=list(CATALOGUE))
    parser.add_argument("--strategies", nargs="+", default=["paper", "random"], choices=STRATEGIES)
    parser.add_argument("--seeds", type=int, default=2, help="N seeds (2)")
    parser.add_argument(
        "--first-seed",
        type=int,
        default=0,
        help="seeds FIRST..FIRST+N-1 (0), e.g. 5 for fresh ones",
    )
    parser.add_argument("--num1", type=int, default=10)
    parser.add_argument("--num2", type=int, default=30)
    parser.add_argument("--spacing", type=float, default=0.006, help="evaluation-set spacing (m)")
    parser.add_argument("--option", type=_option, action="append", default=[], help="KEY=VALUE")
    parser.add_argument("--raster", type=Path, help="a dense raster CSV (x_m,y_m,reading)")
    parser.add_argument("--cache", type=Path, default=ROOT / "benchmarks" / "cache")
    parser.add_argument("--out", type=Path, help="write the records and summary as JSON here")
    parser.add_argument(
        "--markdown", type=Path, help="append the tables, command, load and date to this file"
    )
    parser.add_argument("--label", default="", help="a title for the --markdown block")
    args = parser.parse_args(argv)
    if args.seeds < 1:
        parser.error("--seeds must be >= 1")
    if args.first_seed < 0:
        parser.error("--first-seed must be >= 0")
    return args


def _fmt(x: float | None, digits: int = 3) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def table(summary: dict, strategies: list[str]) -> str:
    """Markdown table of the per-object material headline."""
    lines = [
        "| object | strategy | material @20 | material @40 | / random @40 "
        "| probes to random's | IoU | found <= 5 mm |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, per in summary.items():
        for s in strategies:
            e = per[s]
            loc = e["localisation"]
            iou = found = "-"
            if loc is not None:
                iou = _fmt(loc["iou_mean"], 2)
                found = ", ".join(
                    f"{k.removeprefix('inclusion_')} {v['found']}/{v['seeds']}"
                    for k, v in loc["inclusions"].items()
                )
            at20 = (e["material_at_20"] or {}).get("mean")
            at40 = (e["material_at_40"] or {}).get("mean")
            lines.append(
                f"| {name} | {s} | {_fmt(at20)} | {_fmt(at40)} | {_fmt(e['vs_random'], 2)} "
                f"| {e['probes_to_random_final'] or 'not reached'} | {iou} | {found} |"
            )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    options = tuple(sorted(dict(args.option).items()))
    start = time.perf_counter()
    load = os.getloadavg()[0]
    print(f"load {load:.1f}; options {dict(options)}", flush=True)
    records = []
    for name in args.objects:
        truth = evaluation_set(name, args.spacing, args.cache)
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            job = Job(name, seed, tuple(args.strategies), args.num1, args.num2, args.cache, options)
            record = run_job(job, truth)
            records.append(record)
            print(f"{name} seed {seed}: {record['job_wall_s']:.0f} s", flush=True)
        done = {name: material_headline(records, name, args.strategies)}
        print(table(done, args.strategies), flush=True)
    summary = {n: material_headline(records, n, args.strategies) for n in args.objects}
    text = table(summary, args.strategies)
    if args.raster is not None:
        raster = raster_section(
            args.raster,
            args.strategies,
            args.seeds,
            5,
            35,
            planner_options=dict(options),
            first_seed=args.first_seed,
        )
        text += "\n\n| raster | " + " | ".join(args.strategies) + " |\n|---|"
        text += "---|" * len(args.strategies) + "\n| NRMSE @40 (/ random) | "
        text += " | ".join(
            f"{h['nrmse_at_end']:.3f} ({_fmt(h['vs_random'], 2)})"
            for h in (raster["headline"][s] for s in args.strategies)
        )
        text += " |"
    steps = {
        s: float(np.median(np.concatenate([r["strategies"][s]["step_s"] for r in records])))
        for s in args.strategies
    }
    text += "\n\nmedian planner step: " + ", ".join(
        f"{s} {1e3 * v:.1f} ms" for s, v in steps.items()
    )
    text += f"\nwall {time.perf_counter() - start:.0f} s, load {os.getloadavg()[0]:.1f}"
    print(text, flush=True)
    if args.markdown is not None:
        command = " ".join(
            ["python -m benchmarks.iterate", *(sys.argv[1:] if argv is None else argv)]
        )
        date = dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M")
        with args.markdown.open("a") as f:
            f.write(
                f"### {args.label or command}\n\n`{command}` ({date} UTC, seeds {args.first_seed}.."
            )
            f.write(f"{args.first_seed + args.seeds - 1}, load at start {load:.1f})\n\n{text}\n\n")
    if args.out is not None:
        args.out.write_text(json.dumps({"summary": summary, "records": records}, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
