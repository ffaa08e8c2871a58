"""Median planner step: the fast exact engine against plain scikit-learn refits (issue 4).

A step is what the robot waits for between two probes: ``add_measurement`` (absorb the
result, update both layers) plus ``next_target`` (score every candidate, pick one). Each
session plans ``num1`` GP1 and ``num2`` GP2 probes on the synthetic 12 x 8 x 3 cm steak
(:mod:`hardprobe.planning.synthetic`, 2 mm camera noise) with ideal probe answers. Columns:

- ``p1``: median phase-1 step; ``p2@60``: median step with at least 60 probes taken;
- ``all``: median over every step; ``ratio``: reference / fast for the same column;
- ``GP1 catch-up``: the first ``predict_height`` after the session, which absorbs the
  phase-2 ``z-`` heights GP1 takes lazily (fast) or refits GP1 once (reference).

A first untimed session on a 300-point cloud warms up the imports. The reference runs
only at sizes where its median phase-1 step is expected to finish within ``--ref-limit``
seconds (cubic extrapolation from the previous size), and stops a session
at the first step that exceeds it.

With several ``--strategy`` names each size runs every one in turn (same cloud, same run), one
row each, so an old and a new rule are timed side by side under the same load.

``--clock cpu`` times each step by the process's CPU time (all its threads) instead of the wall
clock: on a shared machine at ``nice 19`` a step's wall time is mostly the time it waits for a
core, its CPU time is what the code costs.

Usage: ``python benchmarks/planner_speed.py [--sizes 1000 2000 5000 10000] [--strategy hybrid ...]``
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import numpy as np
import sklearn

from hardprobe.planning import STRATEGIES, TwoLayerGpPlanner
from hardprobe.planning.strategies import DEFAULT_STRATEGY
from hardprobe.planning.synthetic import SyntheticSteak

NOISE = 0.002


CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}


def run(
    cloud: np.ndarray, steak: SyntheticSteak, engine: str, strategy: str, args, limit: float
) -> dict:
    """Time one session by ``args.clock``; stops early when a step exceeds ``limit`` seconds."""
    clock = CLOCKS[args.clock]
    start = clock()
    planner = TwoLayerGpPlanner(
        cloud,
        num1=args.num1,
        num2=args.num2,
        strategy=strategy,
        seed=0,
        engine=engine,
        direction_options={"facet_tolerance": 3 * NOISE},
    )
    target = planner.next_target()
    setup = clock() - start
    steps: list[tuple[int, int, float]] = []
    while target is not None:
        result = steak.answer(target)
        start = clock()
        planner.add_measurement(result)
        target = planner.next_target()
        elapsed = clock() - start
        steps.append((result.target.phase, result.index + 1, elapsed))
        if elapsed > limit:
            break
    complete = target is None
    start = clock()
    if complete:
        planner.predict_height(np.zeros((1, 2)))
    catch_up = clock() - start if complete else float("nan")
    return {
        "setup": setup,
        "steps": steps,
        "complete": complete,
        "catch_up": catch_up,
        "top": int(np.count_nonzero(planner.top_surface)),
        "e1": planner.candidate_counts[1],
        "e2": planner.candidate_counts[2],
    }


def medians(session: dict, num1: int) -> dict:
    steps = session["steps"]

    def med(rows):
        return float(np.median([t for *_, t in rows])) if rows else float("nan")

    return {
        "p1": med([s for s in steps if s[0] == 1 and s[1] < num1]),
        "p2@60": med([s for s in steps if s[1] >= 60]),
        "all": med(steps),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 2000, 5000, 10000])
    parser.add_argument("--num1", type=int, default=30)
    parser.add_argument("--num2", type=int, default=60)
    parser.add_argument("--ref-limit", type=float, default=60.0)
    parser.add_argument(
        "--strategy", nargs="+", default=[DEFAULT_STRATEGY], choices=STRATEGIES, metavar="NAME"
    )
    parser.add_argument("--clock", choices=tuple(CLOCKS), default="wall")
    args = parser.parse_args()
    if args.num1 + args.num2 <= 60:
        parser.error("num1 + num2 must exceed 60 to time steps with 60 probes taken")
    print(
        f"machine: {platform.platform()}, {platform.processor() or platform.machine()}, "
        f"os.cpu_count() = {os.cpu_count()}"
    )
    print(
        f"python {platform.python_version()}, numpy {np.__version__}, "
        f"scikit-learn {sklearn.__version__}"
    )
    print(f"command: {' '.join([sys.executable, *sys.argv])}")
    print(
        f"session: num1 = {args.num1}, num2 = {args.num2}, strategy {' '.join(args.strategy)}, "
        f"synthetic steak, noise {NOISE} m, clock {args.clock}"
    )
    print(f"start: {time.strftime('%H:%M:%S', time.gmtime())} UTC, load {os.getloadavg()}")
    header = (
        f"{'cloud':>6} {'strategy':>10} {'GP1 rows':>8} {'E1':>4} {'E2':>5} {'setup s':>7} | "
        f"{'fast ms: p1':>11} {'p2@60':>6} {'all':>6} | "
        f"{'ref ms: p1':>10} {'p2@60':>6} {'all':>6} | "
        f"{'ratio: p1':>9} {'p2@60':>6} {'all':>5} | {'catch-up ms fast/ref':>20}"
    )
    print(header)
    steak = SyntheticSteak()
    warm_up = steak.sample(300, noise=NOISE, seed=1)
    run(warm_up, steak, "fast", args.strategy[0], args, limit=float("inf"))
    for strategy in args.strategy:
        _sizes(steak, strategy, args)


def _sizes(steak: SyntheticSteak, strategy: str, args) -> None:
    """One row per size for ``strategy``."""
    previous: tuple[int, float] | None = None
    for n in args.sizes:
        cloud = steak.sample(n, noise=NOISE, seed=0)
        fast = run(cloud, steak, "fast", strategy, args, limit=float("inf"))
        f = medians(fast, args.num1)
        estimate = None if previous is None else previous[1] * (n / previous[0]) ** 3
        if estimate is not None and estimate > args.ref_limit:
            ref, r = None, {"p1": float("nan"), "p2@60": float("nan"), "all": float("nan")}
        else:
            ref = run(cloud, steak, "sklearn", strategy, args, limit=args.ref_limit)
            r = medians(ref, args.num1)
            previous = (n, r["p1"])
        ref_note = (
            "skipped (est. > limit)"
            if ref is None
            else ""
            if ref["complete"]
            else "stopped: step > limit"
        )
        catch_up = "-" if ref is None else f"{1e3 * ref['catch_up']:.0f}"
        print(
            f"{n:>6} {strategy:>10} {fast['top']:>8} {fast['e1']:>4} {fast['e2']:>5} "
            f"{fast['setup']:>7.2f} | "
            f"{1e3 * f['p1']:>11.2f} {1e3 * f['p2@60']:>6.2f} {1e3 * f['all']:>6.2f} | "
            f"{1e3 * r['p1']:>10.1f} {1e3 * r['p2@60']:>6.1f} {1e3 * r['all']:>6.1f} | "
            f"{r['p1'] / f['p1']:>9.0f} {r['p2@60'] / f['p2@60']:>6.0f} "
            f"{r['all'] / f['all']:>5.0f} | "
            f"{1e3 * fast['catch_up']:>9.0f} / {catch_up:<8} {ref_note}",
            flush=True,
        )


if __name__ == "__main__":
    main()
