"""Real data: the planner on a dense raster palpation, each target answered by the nearest
real probe (issue 12).

A raster CSV has a header and the columns ``x_m, y_m, reading``: probe positions in the
phantom's plane (m) and a positive reading that grows with stiffness (a force at a fixed
depth, or a hardness). The raster stands as a flat cloud at ``RASTER_Z`` with normals up,
every point probed in ``z-``; the planner runs ``num1`` GP1 + ``num2`` GP2 probes with
``edge_inset = 0`` (a raster lies inside its phantom: it has no free edge), and each target
reads the raster's nearest probe. After every probe the map is scored at every raster probe:
NRMSE = RMSE / (max - min reading). The file is read where it is; nothing is copied.

``python -m benchmarks.raster PATH [--strategies ...] [--seeds 5] [--out benchmarks/results]``
writes the section alone as ``<out>/raster.json``, which ``python -m benchmarks.run
--report-only`` puts into BENCHMARKS.md beside the accuracy run's sections.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from hardprobe.planning import STRATEGIES, TwoLayerGpPlanner
from hardprobe.probing.records import ProbeResult

#: Height (m) of the flat cloud the raster stands as.
RASTER_Z = 0.02


def read_raster(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(n, 2) positions (m) and (n,) readings of a raster CSV; a clear error if malformed."""
    path = Path(path)
    if not path.is_file():
        raise SystemExit(f"--raster {path}: no such file")
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except ValueError as error:
        raise SystemExit(f"--raster {path}: not a CSV of x_m,y_m,reading ({error})") from None
    if data.shape[1] != 3 or data.shape[0] < 10:
        raise SystemExit(f"--raster {path}: need >= 10 rows of x_m,y_m,reading, got {data.shape}")
    if not np.all(np.isfinite(data)) or np.any(data[:, 2] <= 0):
        raise SystemExit(f"--raster {path}: readings must be finite and > 0")
    return data[:, :2], data[:, 2]


def run_raster(
    xy: np.ndarray,
    reading: np.ndarray,
    strategy: str,
    seed: int,
    num1: int,
    num2: int,
    planner_options: dict | None = None,
) -> list[float]:
    """NRMSE after each probe of one planner run on the raster (``planner_options``: extra
    ``TwoLayerGpPlanner`` keyword arguments)."""
    cloud = np.column_stack([xy, np.full(xy.shape[0], RASTER_Z)])
    normals = np.tile([0.0, 0.0, 1.0], (xy.shape[0], 1))
    planner = TwoLayerGpPlanner(
        cloud,
        num1,
        num2,
        strategy,
        seed,
        normals=normals,
        spacing=float(np.median(cKDTree(xy).query(xy, k=2)[0][:, 1])) * 2.0,
        edge_inset=0.0,
        directions=["z-"] * xy.shape[0],
        max_kernel_points=300,
        **(planner_options or {}),
    )
    tree = cKDTree(xy)
    spread = float(reading.max() - reading.min())
    curve = []
    target = planner.next_target()
    while target is not None:
        _, i = tree.query(target.point[:2])
        contact = np.array([*xy[i], RASTER_Z]) if target.phase == 2 else target.point.copy()
        planner.add_measurement(
            ProbeResult(
                target=target,
                status="ok",
                contact_point=contact,
                hardness_n_per_mm=float(reading[i]),
            )
        )
        if any(m.used for m in planner.measurements):
            predicted = planner.predict_hardness(cloud)[0]
            curve.append(float(np.sqrt(np.mean((predicted - reading) ** 2)) / spread))
        else:
            curve.append(math.nan)
        target = planner.next_target()
    return curve


def raster_section(
    path: Path,
    strategies: list[str],
    seeds: int,
    num1: int,
    num2: int,
    planner_options: dict | None = None,
    first_seed: int = 0,
) -> dict:
    """Section 5: NRMSE curves per strategy over ``seeds`` seeds from ``first_seed``, and the
    headline numbers."""
    xy, reading = read_raster(path)
    keys = range(first_seed, first_seed + seeds)
    curves = {
        s: [run_raster(xy, reading, s, k, num1, num2, planner_options) for k in keys]
        for s in strategies
    }
    out: dict = {
        "path": str(path),
        "probes": int(xy.shape[0]),
        "num1": num1,
        "num2": num2,
        "seeds": seeds,
        "curves": curves,
        "headline": {},
    }
    n = num1 + num2
    reference = np.nanmean([c[-1] for c in curves["random"]]) if "random" in curves else None
    for s, runs in curves.items():
        a = np.array([c + [math.nan] * (n - len(c)) for c in runs], dtype=float)
        mean = np.nanmean(a, axis=0)
        reach = None
        if reference is not None:
            hits = np.flatnonzero(mean <= reference)
            reach = int(hits[0] + 1) if hits.size else None
        out["headline"][s] = {
            "nrmse_at_20": float(np.nanmean(a[:, 19])) if n >= 20 else None,
            "nrmse_at_end": float(np.nanmean(a[:, -1])),
            "std_at_end": float(np.nanstd(a[:, -1], ddof=1)) if seeds > 1 else 0.0,
            "probes_to_random_final": reach,
            "vs_random": None if reference is None else float(np.nanmean(a[:, -1]) / reference),
        }
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.raster", description=__doc__)
    parser.add_argument("path", type=Path, help="a dense raster CSV (x_m,y_m,reading)")
    parser.add_argument("--strategies", nargs="+", default=list(STRATEGIES), choices=STRATEGIES)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--num1", type=int, default=5)
    parser.add_argument("--num2", type=int, default=35)
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results")
    args = parser.parse_args(argv)
    if args.seeds < 1 or args.num1 < 0 or args.num2 < 0 or args.num1 + args.num2 < 1:
        parser.error("--seeds must be >= 1, --num1/--num2 >= 0 and their sum >= 1")
    start = time.perf_counter()
    section = raster_section(args.path, args.strategies, args.seeds, args.num1, args.num2)
    command = " ".join(["python -m benchmarks.raster", *(sys.argv[1:] if argv is None else argv)])
    section["command"] = command
    section["wall_time_s"] = time.perf_counter() - start
    section["load_average"] = os.getloadavg()[0]
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "raster.json").write_text(json.dumps(section, indent=1) + "\n")
    for s, h in section["headline"].items():
        ratio = h["vs_random"]
        print(f"{s}: NRMSE {h['nrmse_at_end']:.3f}" + ("" if ratio is None else f" ({ratio:.2f})"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
