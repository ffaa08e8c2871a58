"""How good GP2's map can get from 40 probes, whatever the acquisition (issue 12).

Per object and seed: the setup of :func:`benchmarks.exploration.run_job` (cached camera cloud,
evaluation set, material bands, the ideal probe as oracle, the default planner) and phase 1's
10 probes as the default planner places them. Then the 30 phase-2 probes are chosen by designs
over the planner's own phase-2 candidates (probeable cloud points, each with the planner's
direction), at most ``--pool`` of them (farthest-point subsample), each answered by the same
oracle: target the cloud point, contact point the one :func:`surface_point` gives, learned only
when :func:`usable`. Every design's probes are fed in order to a fresh GP2
(:class:`~hardprobe.planning.layers.HardnessLayer` with the planner's settings, so its map after
40 probes is the planner's for the same probes) and scored with the material metric of
:func:`benchmarks.exploration.material_scores`.

Designs: ``default`` (the planner's own phase 2, as a check: it equals ``run_job``'s number);
``fps`` (farthest points from the phase-1 probes over the pool); ``random`` (mean and best of
``--random`` random 30-subsets of the pool; the best knows the truth); ``greedy`` (one probe at a
time, the usable pool probe whose reading most lowers the true material RMSE, with GP2's
hyperparameters of that probe count held fixed); ``greedy_refit`` (the same, the best of its 10
first choices by the exact refitted score); ``fps_N`` (N phase-2 probes by farthest points: does
the model converge with more data?). ``reachable`` repeats a score on the material points
within one evaluation spacing of a candidate with the same direction (the others no session
can press, e.g. side faces below the lowest lateral probe height).

Usage (measured: 20-90 s per object and seed with the pool cached, 2-core machine, load 3-5)::

    nice -n 19 python -m benchmarks.design_bounds --objects winding_tube palpation_phantom \\
        --pool-cache /tmp/pools > /tmp/bounds.log 2>&1 &
"""

from __future__ import annotations

import argparse
import copy
import json
from pathlib import Path

import numpy as np
from scipy.linalg import cho_solve, cholesky, solve_triangular
from scipy.spatial import cKDTree

from benchmarks.clouds import capture_cloud, scenario_yaml
from benchmarks.exploration import _Oracle, material_scores, session_direction_options
from benchmarks.truth import ObjectGeometry, evaluation_set
from hardprobe.catalogue import CATALOGUE
from hardprobe.planning import TwoLayerGpPlanner
from hardprobe.planning.layers import HardnessLayer
from hardprobe.planning.planner import HARDNESS_RESTARTS, farthest_points, surface_point
from hardprobe.planning.scaling import InputScaler
from hardprobe.probing.protocol import ProbeProtocol
from hardprobe.probing.records import ProbeTarget, usable
from hardprobe.station import load_scenario
from hardprobe.station.ideal_probe import IdealProbe

ROOT = Path(__file__).resolve().parent.parent
#: Evaluation-set spacing (m), as the benchmark's.
SPACING = 0.006

Probe = tuple[np.ndarray, float]


class DesignSetup:
    """One object and seed: phase 1 done by the default planner, the oracle's readings at the
    pool of phase-2 candidates, and the scorer."""

    def __init__(
        self,
        name: str,
        seed: int,
        num1: int = 10,
        pool_size: int = 1200,
        cache_dir: Path = ROOT / "benchmarks" / "cache",
        pool_cache: Path | None = None,
    ) -> None:
        self.name, self.seed = name, seed
        self.truth = evaluation_set(name, SPACING, cache_dir)
        cloud = capture_cloud(name, seed, cache_dir)
        self.cloud = cloud.points
        self.oracle = _Oracle(IdealProbe(load_scenario(data=scenario_yaml(name, seed))))
        geometry = ObjectGeometry(name)
        self.bands = geometry.material_bands(
            self.truth.points, self.truth.normals, ProbeProtocol().edge_inset_m
        )
        self.names = [r.name.split("::")[-1] for r in geometry.regions]
        self.spread = float(np.ptp(self.truth.hardness))
        self.planner = TwoLayerGpPlanner(
            cloud.points,
            num1,
            30,
            seed=seed,
            normals=cloud.normals,
            direction_options=session_direction_options(),
        )
        target = self.planner.next_target()
        while target is not None and target.phase == 1:
            self.planner.add_measurement(self.oracle(target))
            target = self.planner.next_target()
        self.phase1: list[Probe] = [
            (m.contact_point, m.hardness) for m in self.planner.measurements if m.used
        ]
        candidates = np.flatnonzero(self.planner.candidate_mask(2))
        directions = self.planner.directions
        self.pool = candidates
        if candidates.size > pool_size:
            self.pool = np.sort(candidates[farthest_points(self.cloud[candidates], pool_size)])
        self._read_pool(directions, pool_cache)
        self.reachable = np.zeros(len(self.truth), dtype=bool)
        for d in np.unique(self.truth.directions):
            rows = candidates[directions[candidates] == d]
            at = np.flatnonzero(self.truth.directions == d)
            if rows.size:
                gap, _ = cKDTree(self.cloud[rows]).query(self.truth.points[at])
                self.reachable[at[gap <= SPACING]] = True
        self.scaler = InputScaler.from_cloud(self.cloud)

    def _read_pool(self, directions: np.ndarray, pool_cache: Path | None) -> None:
        """The oracle's contact point, hardness and usability at every pool candidate."""
        path = None if pool_cache is None else pool_cache / f"pool_{self.name}_{self.seed}.npz"
        if path is not None and path.is_file():
            stored = np.load(path)
            if np.array_equal(stored["pool"], self.pool):
                self.contacts, self.k, self.ok = stored["contacts"], stored["k"], stored["ok"]
                return
        contacts = np.full((self.pool.size, 3), np.nan)
        self.k = np.full(self.pool.size, np.nan)
        self.ok = np.zeros(self.pool.size, dtype=bool)
        for i, j in enumerate(self.pool):
            target = ProbeTarget(0, 2, self.cloud[j], str(directions[j]), cloud_index=int(j))
            r = self.oracle(target)
            if usable(r.status, r.contact_point, r.hardness_n_per_mm):
                contacts[i], self.k[i], self.ok[i] = surface_point(r), r.hardness_n_per_mm, True
        self.contacts = contacts
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            np.savez(path, pool=self.pool, contacts=contacts, k=self.k, ok=self.ok)

    def layer(self, probes: list[Probe]) -> HardnessLayer:
        """GP2 with the planner's settings, trained on ``probes`` in order."""
        gp = HardnessLayer(
            self.scaler, self.cloud, seed=self.seed, n_restarts=HARDNESS_RESTARTS, kernel="rbf"
        )
        for point, hardness in probes:
            gp.add(point, hardness)
        return gp

    def probes(self, rows: list[int]) -> list[Probe]:
        """Phase 1's probes, then the pool's ``rows`` (unusable ones add nothing)."""
        return self.phase1 + [(self.contacts[i], float(self.k[i])) for i in rows if self.ok[i]]

    def score(self, probes: list[Probe]) -> dict:
        """The material scores of GP2's map (lognormal median) from ``probes``."""
        predicted = np.exp(self.layer(probes).predict(self.truth.points)[0])
        scores = material_scores(predicted, self.truth.hardness, self.bands, self.names)
        keep = self.bands.material & self.reachable
        error = predicted[keep] - self.truth.hardness[keep]
        scores["reachable_nrmse"] = float(np.sqrt(np.mean(error**2)) / self.spread)
        return scores


def default_probes(s: DesignSetup) -> list[Probe]:
    """The default planner's own phase 2 from the same phase 1."""
    planner = copy.deepcopy(s.planner)
    target = planner.next_target()
    while target is not None:
        planner.add_measurement(s.oracle(target))
        target = planner.next_target()
    return [(m.contact_point, m.hardness) for m in planner.measurements if m.used]


def farthest_design(s: DesignSetup, n: int) -> list[int]:
    """``n`` pool rows by farthest-point sampling, continued from the phase-1 probes."""
    points = s.cloud[s.pool]
    gap = np.full(len(points), np.inf)
    for point, _ in s.phase1:
        gap = np.minimum(gap, np.linalg.norm(points - point, axis=1))
    rows = []
    for _ in range(min(n, len(points))):
        rows.append(int(np.argmax(gap)))
        gap = np.minimum(gap, np.linalg.norm(points - points[rows[-1]], axis=1))
    return rows


def greedy_design(s: DesignSetup, n: int, shortlist: int = 0) -> list[int]:
    """``n`` usable pool rows, each the one whose reading most lowers the true material RMSE
    of GP2's map with its current hyperparameters held fixed (rank-one update of the mean, the
    clamp widened by the new reading); with ``shortlist`` the best of that many first choices
    by the exact (refitted) score."""
    material = s.bands.material
    truth = s.truth.hardness[material]
    x_truth = s.scaler.xyz(s.truth.points[material])
    usable_rows = np.flatnonzero(s.ok)
    x_pool = s.scaler.xyz(s.contacts[usable_rows])
    ln_pool = np.log(s.k[usable_rows])
    free = np.ones(usable_rows.size, dtype=bool)
    rows: list[int] = []
    for _ in range(n):
        gp = s.layer(s.probes(rows))
        output, _ = gp._gp()
        kernel = gp.kernel
        X = np.array(gp._X)
        ln = np.array(gp._y)
        L = cholesky(kernel(X) + 1e-10 * np.eye(len(X)), lower=True)
        weights = cho_solve((L, True), output.forward(ln))
        v_truth = solve_triangular(L, kernel(X, x_truth), lower=True)
        v_pool = solve_triangular(L, kernel(X, x_pool), lower=True)
        mean_truth = kernel(x_truth, X) @ weights
        mean_pool = kernel(x_pool, X) @ weights
        var_pool = kernel.diag(x_pool) - np.sum(v_pool**2, axis=0)
        cov = kernel(x_truth, x_pool) - v_truth.T @ v_pool
        gain = (output.forward(ln_pool) - mean_pool) / var_pool
        after = output.mean_back(mean_truth[:, None] + cov * gain[None, :])
        after = np.clip(after, np.minimum(ln.min(), ln_pool), np.maximum(ln.max(), ln_pool))
        error = np.sqrt(np.mean((np.exp(after) - truth[:, None]) ** 2, axis=0))
        error[~free] = np.inf
        best = int(np.argmin(error))
        if shortlist:
            first = np.argsort(error)[:shortlist]
            exact = [
                s.score(s.probes([*rows, int(usable_rows[c])]))["material_nrmse"] for c in first
            ]
            best = int(first[int(np.argmin(exact))])
        free[best] = False
        rows.append(int(usable_rows[best]))
    return rows


def bounds(s: DesignSetup, n_random: int, dense: list[int]) -> dict:
    """Every design's material (and reachable) NRMSE for one setup."""
    out: dict = {"object": s.name, "seed": s.seed, "pool": int(s.pool.size)}

    def put(key: str, probes: list[Probe]) -> None:
        scores = s.score(probes)
        out[key] = scores["material_nrmse"]
        out[key + "_reachable"] = scores["reachable_nrmse"]

    put("default", default_probes(s))
    put("fps", s.probes(farthest_design(s, 30)))
    rng = np.random.default_rng(1000 + s.seed)
    draws = [
        s.score(s.probes(list(rng.choice(s.pool.size, 30, replace=False)))) for _ in range(n_random)
    ]
    material = [d["material_nrmse"] for d in draws]
    out["random_mean"] = float(np.mean(material))
    out["random_best"] = float(np.min(material))
    out["random_best_reachable"] = draws[int(np.argmin(material))]["reachable_nrmse"]
    put("greedy", s.probes(greedy_design(s, 30)))
    put("greedy_refit", s.probes(greedy_design(s, 30, shortlist=10)))
    for n in dense:
        put(f"fps_{n}", s.probes(farthest_design(s, n)))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.design_bounds", description=__doc__)
    parser.add_argument("--objects", nargs="+", default=list(CATALOGUE), choices=list(CATALOGUE))
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--random", type=int, default=20, help="random designs per seed (20)")
    parser.add_argument("--dense", type=int, nargs="*", default=[60, 120, 240])
    parser.add_argument("--pool", type=int, default=1200, help="largest candidate pool (1200)")
    parser.add_argument("--pool-cache", type=Path, help="keep the pools' oracle readings here")
    parser.add_argument("--out", type=Path, help="append one JSON line per object and seed")
    args = parser.parse_args(argv)
    for name in args.objects:
        rows = []
        for seed in range(args.seeds):
            setup = DesignSetup(name, seed, pool_size=args.pool, pool_cache=args.pool_cache)
            rows.append(bounds(setup, args.random, args.dense))
            print(json.dumps(rows[-1]), flush=True)
            if args.out is not None:
                with args.out.open("a") as f:
                    f.write(json.dumps(rows[-1]) + "\n")
        keys = [k for k in rows[0] if k not in ("object", "seed", "pool")]
        print(f"| {name} | design | material NRMSE @40, mean ± std of {len(rows)} seeds |")
        for key in keys:
            v = np.array([r[key] for r in rows])
            print(f"| | {key} | {v.mean():.3f} ± {v.std(ddof=1) if v.size > 1 else 0:.3f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
