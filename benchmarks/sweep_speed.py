"""The sweep's speed-up: the same ``benchmarks.run`` sweep with 1 worker and with N, in one run.

Usage::

    python -m benchmarks.sweep_speed --workers 1 2 -- --quick
    python -m benchmarks.sweep_speed --workers 1 2 -- --quick --objects raw_steak --seeds 2

Everything after ``--`` goes to ``python -m benchmarks.run`` (``--out``, ``--markdown`` and
``--workers`` are set here). Each worker count runs in a fresh output folder, the camera
clouds and truth sets warmed in a shared cache first (so every count finds them cached). Prints
the machine, the command, wall time per worker count, the speed-up over the first and whether
the result files are byte-identical to the first's. Give the load average with the table: the
speed-up means something on an otherwise idle machine only.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks import run
from benchmarks.clouds import capture_cloud

ROOT = Path(__file__).resolve().parent.parent


def result_files(out: Path) -> dict[str, bytes]:
    """The job result files (timings left out) of a ``benchmarks.run`` output folder."""
    return {
        p.name: p.read_bytes()
        for p in sorted((out / "jobs").glob("*/*.json"))
        if not p.name.endswith(".timing.json")
    }


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    split = argv.index("--") if "--" in argv else len(argv)
    ours, run_args = argv[:split], argv[split + 1 :]
    parser = argparse.ArgumentParser(prog="python -m benchmarks.sweep_speed", description=__doc__)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = parser.parse_args(ours)
    if any(w < 1 for w in args.workers):
        parser.error(f"--workers must all be >= 1, got {args.workers}")
    scratch = Path(tempfile.mkdtemp(prefix="sweep-speed-"))
    cache = scratch / "cache"
    base = [sys.executable, "-m", "benchmarks.run", *run_args, "--cache", str(cache)]
    settings = run.parse_args([*run_args, "--cache", str(cache)])
    print("warming the cache (camera clouds and truth sets, not timed)", flush=True)
    for name in settings.settings["objects"]:
        run._truth(name, settings.settings, cache, settings.max_eval_points)
        for seed in range(settings.settings["seeds"]):
            capture_cloud(name, seed, cache)
    print(
        f"machine: {platform.platform()}, {os.cpu_count()} cores, python {sys.version.split()[0]}"
    )
    print(f"command: python -m benchmarks.sweep_speed {' '.join(argv)}")
    rows = []
    for workers in args.workers:
        out = scratch / f"workers-{workers}"
        command = [
            *base,
            "--workers",
            str(workers),
            "--out",
            str(out),
            "--markdown",
            str(out / "BENCHMARKS.md"),
        ]
        start = time.perf_counter()
        done = subprocess.run(command, cwd=ROOT, stdout=subprocess.DEVNULL)
        wall = time.perf_counter() - start
        if done.returncode != 0:
            print(f"{workers} workers: benchmarks.run exited {done.returncode}", file=sys.stderr)
            return 1
        rows.append((workers, wall, result_files(out)))
        print(f"{workers} workers: {wall:.0f} s", flush=True)
    print("\n| workers | wall s | speed-up | result files identical to the first |")
    print("|---|---|---|---|")
    first_wall, first_files = rows[0][1], rows[0][2]
    for workers, wall, files in rows:
        same = "yes" if files == first_files else "NO"
        print(f"| {workers} | {wall:.0f} | {first_wall / wall:.2f} | {same} ({len(files)} files) |")
    print(f"\nload average at the end: {os.getloadavg()}; outputs in {scratch}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
