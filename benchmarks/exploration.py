"""One benchmark job: every strategy explores one object's camera cloud with the ideal probe.

The arm is not simulated. The planner (:class:`~hardprobe.planning.TwoLayerGpPlanner`, the
session's direction options) runs on the real segmented camera cloud T0 of the object
(:mod:`benchmarks.clouds`, camera noise seeded by the job's seed); each of its targets is
answered by :class:`~hardprobe.station.ideal_probe.IdealProbe` at the planner's target point
and direction, with the ideal probe's contact point and hardness. After every probe the
planner's predicted hardness is scored at the evaluation set (true surface points with
ideal-probe hardness, :mod:`benchmarks.truth`), which is not the planner's candidates.

The strategies of a job share one planner construction: the constructor's result depends on
the cloud, seed and options only (the strategy is just stored), so each strategy starts from
a deep copy with its ``strategy`` set, which saves the ~10 s GP1 setup per strategy.
:func:`planner_for` does that and ``tests/test_benchmarks.py`` checks it against a fresh
construction.
"""

from __future__ import annotations

import copy
import dataclasses as dc
import math
import time
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

from benchmarks.clouds import capture_cloud, scenario_yaml
from benchmarks.truth import EvaluationSet, MaterialBands, ObjectGeometry
from hardprobe.planning import STRATEGIES, TwoLayerGpPlanner
from hardprobe.probing.protocol import ProbeProtocol
from hardprobe.probing.records import ProbeResult
from hardprobe.station import load_scenario
from hardprobe.station.ideal_probe import IdealProbe
from hardprobe.station.session import SessionConfig, planner_options


@dc.dataclass(frozen=True)
class Job:
    """One object and seed: the seed sets the camera noise and the planner."""

    object_name: str
    seed: int
    strategies: tuple[str, ...]
    num1: int
    num2: int
    cache_dir: Path | None
    #: Extra ``TwoLayerGpPlanner`` keyword arguments, as sorted (key, value) pairs.
    planner_kwargs: tuple[tuple[str, object], ...] = ()


def session_direction_options() -> dict:
    """The direction options a default session gives its planner (station/session.py)."""
    return dict(planner_options(SessionConfig())["direction_options"])


def planner_for(base: TwoLayerGpPlanner, strategy: str) -> TwoLayerGpPlanner:
    """A copy of a not yet started planner that uses ``strategy``."""
    if strategy not in STRATEGIES:
        raise ValueError(f"unknown strategy {strategy!r}; expected one of {STRATEGIES}")
    if base.measurements or base.stop_reasons[1] is not None:
        raise ValueError("planner_for needs a planner that has not proposed or absorbed a probe")
    planner = copy.deepcopy(base)
    planner.strategy = strategy
    return planner


def map_errors(predicted: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """(normalised RMSE, Spearman rank correlation) of predicted vs true hardness (N/mm).

    NRMSE = RMSE / (max - min of the true hardness)."""
    predicted, truth = np.asarray(predicted, float), np.asarray(truth, float)
    if predicted.shape != truth.shape or truth.ndim != 1 or truth.size < 2:
        raise ValueError(
            f"need two equal 1-D arrays of >= 2 values, got {predicted.shape} {truth.shape}"
        )
    spread = float(truth.max() - truth.min())
    if not spread > 0:
        raise ValueError("the true hardness is constant: NRMSE is undefined")
    nrmse = float(np.sqrt(np.mean((predicted - truth) ** 2)) / spread)
    rho = math.nan if np.ptp(predicted) == 0 else float(spearmanr(predicted, truth).statistic)
    return nrmse, rho


def material_scores(
    predicted: np.ndarray, truth: np.ndarray, bands: MaterialBands, names: list[str]
) -> dict:
    """The map's error on the material and, beside it, in the bands (issue 12).

    All NRMSEs are RMSE / (max - min of the whole evaluation set's true hardness), so they
    compare across subsets: ``material_nrmse`` over the points at least the edge inset from
    free edges and seams, ``material_log_rmse`` the RMSE of ln(predicted / true) there,
    ``edge_nrmse`` / ``seam_nrmse`` over the bands, ``region_nrmse`` per region's material
    points. None where a subset is empty."""
    predicted, truth = np.asarray(predicted, float), np.asarray(truth, float)
    spread = float(truth.max() - truth.min())

    def nrmse(mask: np.ndarray) -> float | None:
        if not np.any(mask):
            return None
        return float(np.sqrt(np.mean((predicted[mask] - truth[mask]) ** 2)) / spread)

    m = bands.material
    log_rmse = None
    if np.any(m):
        log_rmse = float(np.sqrt(np.mean(np.log(predicted[m] / truth[m]) ** 2)))
    return {
        "material_nrmse": nrmse(m),
        "material_log_rmse": log_rmse,
        "edge_nrmse": nrmse(bands.edge),
        "seam_nrmse": nrmse(bands.seam),
        "region_nrmse": {name: nrmse(m & (bands.region == k)) for k, name in enumerate(names)},
    }


#: A region whose name (after the model's ``::``) starts with this is an inclusion.
INCLUSION_PREFIX = "inclusion"
#: Grid step (m) of the top-surface map localisation is measured on.
LOCALISATION_GRID = 1e-3


def inclusions(geometry: ObjectGeometry) -> list[int]:
    """Indices of the inclusion regions of an object (none on most catalogue objects)."""
    return [
        k
        for k, r in enumerate(geometry.regions)
        if r.name.split("::")[-1].startswith(INCLUSION_PREFIX)
    ]


def localisation(
    planner: TwoLayerGpPlanner, truth: EvaluationSet, geometry: ObjectGeometry, bands: MaterialBands
) -> dict | None:
    """How well the map finds an object's inclusions from above; None without inclusions.

    The threshold is halfway in ln k (the map's scale) between the materials as the ideal
    probe reads them: the median true hardness of the base region's material points and the
    largest true hardness (their geometric mean). The
    map is evaluated on a ``LOCALISATION_GRID`` raster of the top surface (each node at the
    height of its nearest top truth point); its hard peaks are the maxima of the connected
    components above the threshold (the centroid of a plateau). Reports, per inclusion, the
    x-y distance from its centre to the nearest peak, and the IoU of the hard region (map
    above the threshold vs true hardness above it) over the top truth points.
    """
    found = inclusions(geometry)
    if not found:
        return None
    from scipy import ndimage
    from scipy.spatial import cKDTree

    base = [k for k in range(len(geometry.regions)) if k not in found]
    soft_mask = bands.material & np.isin(bands.region, base)
    k_soft = float(
        np.median(truth.hardness[soft_mask if np.any(soft_mask) else ~np.isin(bands.region, found)])
    )
    k_hard = float(truth.hardness.max())
    threshold = float(np.sqrt(k_soft * k_hard))
    top = truth.top
    top_points = truth.points[top]
    lo, hi = top_points[:, :2].min(axis=0), top_points[:, :2].max(axis=0)
    xs = np.arange(lo[0], hi[0] + 1e-9, LOCALISATION_GRID)
    ys = np.arange(lo[1], hi[1] + 1e-9, LOCALISATION_GRID)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    xy = np.column_stack([gx.ravel(), gy.ravel()])
    tree = cKDTree(top_points[:, :2])
    gap, nearest = tree.query(xy)
    spacing = float(np.median(tree.query(top_points[:, :2], k=2)[0][:, 1]))
    inside = gap <= spacing
    grid = np.full(xy.shape[0], -np.inf)
    grid[inside] = planner.predict_hardness(
        np.column_stack([xy[inside], top_points[nearest[inside], 2]])
    )[0]
    grid = grid.reshape(gx.shape)
    labels, count = ndimage.label(grid > threshold)
    peaks = []
    for c in range(1, count + 1):
        component = labels == c
        best = grid[component].max()
        plateau = component & (grid >= best - 1e-9 * abs(best))
        peaks.append([gx[plateau].mean(), gy[plateau].mean()])
    peaks = np.array(peaks).reshape(-1, 2)
    predicted_top = planner.predict_hardness(top_points)[0]
    true_hard, map_hard = truth.hardness[top] > threshold, predicted_top > threshold
    union = np.count_nonzero(true_hard | map_hard)
    per = {}
    for k in found:
        r = geometry.regions[k]
        centre = 0.5 * (r.aabb_min + r.aabb_max)
        d = np.linalg.norm(peaks - centre[:2], axis=1).min() if peaks.size else None
        per[r.name.split("::")[-1]] = {
            "radius_m": float(0.5 * (r.aabb_max[0] - r.aabb_min[0])),
            "depth_m": float(top_points[:, 2].max() - r.aabb_max[2]),
            "peak_distance_m": None if d is None else float(d),
        }
    return {
        "threshold_n_per_mm": threshold,
        "peaks": len(peaks),
        "iou": float(np.count_nonzero(true_hard & map_hard) / union) if union else None,
        "inclusions": per,
    }


def rmse(values: np.ndarray) -> float | None:
    """Root mean square of the finite values (m), None when there are none."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    return float(np.sqrt(np.mean(v**2))) if v.size else None


class _Oracle:
    """The ideal probe answering planner targets, memoised per (point, direction)."""

    def __init__(self, probe: IdealProbe) -> None:
        self._probe = probe
        self._memo: dict = {}

    def __call__(self, target) -> ProbeResult:
        key = (tuple(np.round(target.point, 9)), target.direction)
        if key not in self._memo:
            self._memo[key] = self._probe.probe(target.point, target.direction)
        return dc.replace(self._memo[key], target=target)


def run_job(job: Job, truth: EvaluationSet) -> dict:
    """Runs every strategy of ``job``; returns its JSON-ready record (see :mod:`benchmarks.run`)."""
    t_job = t0 = time.perf_counter()
    cloud = capture_cloud(job.object_name, job.seed, job.cache_dir)
    t_cloud = time.perf_counter() - t0
    scenario = load_scenario(data=scenario_yaml(job.object_name, job.seed))
    oracle = _Oracle(IdealProbe(scenario))
    geometry = ObjectGeometry(job.object_name)
    protocol = ProbeProtocol()
    bands = geometry.material_bands(truth.points, truth.normals, protocol.edge_inset_m)
    t0 = time.perf_counter()
    base = TwoLayerGpPlanner(
        cloud.points,
        job.num1,
        job.num2,
        job.strategies[0],
        job.seed,
        normals=cloud.normals,
        direction_options=session_direction_options(),
        **dict(job.planner_kwargs),
    )
    t_setup = time.perf_counter() - t0
    top = base.top_surface
    n = cloud.points.shape[0]
    true_top_cloud = geometry.top_height(cloud.points[top, :2])
    raw = {
        "top_height_rmse_m": rmse(cloud.points[top, 2] - true_top_cloud),
        "top_points": int(np.count_nonzero(top)),
        "top_points_off_footprint": int(np.count_nonzero(~np.isfinite(true_top_cloud))),
        "lateral_rmse_m": rmse(geometry.distance(cloud.points[~top])),
        "lateral_points": int(np.count_nonzero(~top)),
    }
    truth_top_xy = truth.points[truth.top, :2]
    truth_top_z = truth.points[truth.top, 2]
    raw["gp1_before_probes_height_rmse_m"] = rmse(
        base.predict_height(truth_top_xy)[0] - truth_top_z
    )
    record = {
        "object": job.object_name,
        "seed": job.seed,
        "cloud_points": n,
        "candidates": {str(k): v for k, v in base.candidate_counts.items()},
        "cloud_time_s": t_cloud,
        "planner_setup_s": t_setup,
        "raw_geometry": raw,
        "bands": {
            "material": int(np.count_nonzero(bands.material)),
            "edge": int(np.count_nonzero(bands.edge)),
            "seam": int(np.count_nonzero(bands.seam)),
            "regions": [r.name.split("::")[-1] for r in geometry.regions],
            "region_points": {
                r.name.split("::")[-1]: int(np.count_nonzero(bands.material & (bands.region == k)))
                for k, r in enumerate(geometry.regions)
            },
        },
        "strategies": {},
    }
    for strategy in job.strategies:
        planner = planner_for(base, strategy)
        record["strategies"][strategy] = _explore(
            planner, oracle, truth, geometry, bands, cloud.points, top
        )
    record["job_wall_s"] = time.perf_counter() - t_job
    return record


def _explore(
    planner: TwoLayerGpPlanner,
    oracle: _Oracle,
    truth: EvaluationSet,
    geometry: ObjectGeometry,
    bands: MaterialBands,
    raw_points: np.ndarray,
    top: np.ndarray,
) -> dict:
    """Runs one planner to the end; error curves, step times, targets and geometry errors."""
    n = raw_points.shape[0]
    nrmse, rho, steps, targets, statuses = [], [], [], [], {}
    names = [r.name.split("::")[-1] for r in geometry.regions]
    scores: dict = {
        "material_nrmse": [],
        "material_log_rmse": [],
        "edge_nrmse": [],
        "seam_nrmse": [],
        "region_nrmse": {name: [] for name in names},
    }
    gp1_after_phase1 = None
    truth_top_xy, truth_top_z = truth.points[truth.top, :2], truth.points[truth.top, 2]
    target = planner.next_target()
    while target is not None:
        result = oracle(target)
        statuses[result.status] = statuses.get(result.status, 0) + 1
        targets.append([*map(float, target.point), target.direction])
        start = time.perf_counter()
        planner.add_measurement(result)
        target = planner.next_target()
        steps.append(time.perf_counter() - start)
        if gp1_after_phase1 is None and (target is None or target.phase == 2):
            gp1_after_phase1 = rmse(planner.predict_height(truth_top_xy)[0] - truth_top_z)
        if any(m.used for m in planner.measurements):
            predicted, _ = planner.predict_hardness(truth.points)
            e, r = map_errors(predicted, truth.hardness)
            material = material_scores(predicted, truth.hardness, bands, names)
        else:
            e, r = math.nan, math.nan
            material = {k: None for k in scores} | {"region_nrmse": dict.fromkeys(names)}
        nrmse.append(e)
        rho.append(r)
        for key, value in material.items():
            if key == "region_nrmse":
                for name in names:
                    scores[key][name].append(value[name])
            else:
                scores[key].append(value)
    final = planner.hardness_map()
    refined = final.points[:n]
    explored = final.explored[:n]
    lateral_probed = ~top & explored
    raw_lateral = refined_lateral = None
    if np.any(lateral_probed):
        raw_lateral = rmse(geometry.distance(raw_points[lateral_probed]))
        refined_lateral = rmse(geometry.distance(refined[lateral_probed]))
    return {
        "nrmse": nrmse,
        "spearman": rho,
        **scores,
        "localisation": localisation(planner, truth, geometry, bands)
        if any(m.used for m in planner.measurements)
        else None,
        "step_s": steps,
        "statuses": statuses,
        "targets": targets,
        "stop_reasons": {str(k): v for k, v in planner.stop_reasons.items()},
        "geometry": {
            "gp1_after_phase1_height_rmse_m": gp1_after_phase1,
            "refined_top_height_rmse_m": rmse(
                refined[top, 2] - geometry.top_height(refined[top, :2])
            ),
            "refined_lateral_rmse_m": rmse(geometry.distance(refined[~top])),
            "probed_lateral_points": int(np.count_nonzero(lateral_probed)),
            "probed_lateral_raw_rmse_m": raw_lateral,
            "probed_lateral_rmse_m": refined_lateral,
        },
    }
