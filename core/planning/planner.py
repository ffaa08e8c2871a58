"""The two-layer Gaussian-process planner of the paper's Algorithm 1 (Sec. II-B, II-C).

Phase 1 (GP1, z = f(x, y)): ``num1`` probes in ``z-`` at points of the exploration space
E1 (grid points inside the object's outline whose ``z-`` probe is valid at GP1's height);
each adds (P*, z*) to GP1 and (P*, z*, k*) to T2. Phase 2 (GP2, ln k = h(x, y, z)):
``num2`` probes at points of E2 = T0 (the raw cloud) in the direction
:func:`hardprobe.perception.choose_directions` gives; each corrects that point's
coordinate in the refined cloud, adds a ``z-`` probe's height to GP1, and adds
(S*, z~*, k*) to T2.

Decisions beyond the paper (each documented where it is implemented):

- Every target keeps the protocol's ``edge_inset_m`` (ball radius + press depth, 6.5 mm)
  from the edges of the face it presses, in E1 and in phase 2 (:func:`_keep_off_the_edges`):
  a press nearer a free edge measures the edge. The paper's exploration space runs to the outline.
- GP1 is trained on the raw cloud's top surface (:mod:`hardprobe.planning.surface`), not
  all of T0, and probes carry their own, small noise (:mod:`hardprobe.planning.layers`).
- Hardness is modelled as ln k, so predictions stay positive; :meth:`predict_hardness`
  returns the lognormal median exp(mu) and std exp(mu + s^2/2) sqrt(exp(s^2) - 1) (N/mm),
  where (mu, s) is GP2's predictive distribution of ln k including its white noise
  (the spread of a new probe's reading there). The median, not the mean exp(mu + s^2/2), is
  the point estimate: away from the probes s is the prior's, and the mean there was 10-1000x
  the largest hardness probed (the benchmark's ``travel`` runs).
- Phase-2 heights reach GP1 lazily: they are absorbed on the next :meth:`predict_height`
  or :meth:`hardness_map` call, which keeps a phase-2 step linear in the cloud size
  (nothing in phase 2 reads GP1).
- Every target counts against its phase's budget whether or not the probe succeeds; a
  failed probe, a missing contact point or a non-positive/NaN hardness marks the target
  probed (never proposed again) and adds no training data (with a warning unless the
  probe's own status says it failed).
- A phase ends early when its eligible candidates run out, or by the stopping rule when the
  largest latent std over them falls below ``stop_height_std`` (m, phase 1) or
  ``stop_log_hardness_std`` (natural-log units, phase 2); see :attr:`stop_reasons`.
- With ``num1 = 0`` (or no usable phase-1 probe) GP2 starts without data; its
  acquisition is flat, and the first phase-2 target is ``grid``'s (the candidate nearest
  the candidates' centroid, then the farthest from all probes) until a hardness is known.
- The default ``hybrid_ivr`` (like ``hybrid``) picks phase 1's targets (still ``z-`` probes
  of E1 that train GP1) by GP2's posterior at the cloud's top point nearest each E1 point,
  not by GP1's height std (:mod:`hardprobe.planning.strategies`); ``paper`` keeps
  Algorithm 1's GP1 std.
- Exact duplicate rows of the cloud are kept in the map, but only their first occurrence
  is a candidate or a GP1 training row.

Length: ~570 lines because it is one estimator, :class:`TwoLayerGpPlanner`, whose two phases
share the candidate sets, both layers and the budgets; the layers, kernels, engine, strategies
and surface selection are modules of their own.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from sklearn.gaussian_process.kernels import Kernel

from hardprobe.frames import DIRECTION_NAMES, direction_vector
from hardprobe.perception import (
    RefinedCloud,
    choose_directions,
    distance_to_outline,
    exploration_space,
    object_outline,
    points_in_outline,
)
from hardprobe.planning.gp_engine import IncrementalGp
from hardprobe.planning.gp_reference import SklearnGp
from hardprobe.planning.hardness_map import HardnessMap
from hardprobe.planning.layers import HardnessLayer, HeightLayer
from hardprobe.planning.scaling import InputScaler
from hardprobe.planning.strategies import (
    DEFAULT_STRATEGY,
    HARDNESS_PHASE1,
    PHASE2_RULES,
    STRATEGIES,
    Posterior,
    TravelModel,
    boundary_turn,
    covering_lattice,
    lattice_pick,
    phase2_score,
    pick,
)
from hardprobe.planning.surface import top_surface_mask
from hardprobe.planning.two_material import MaterialSplit, TwoMaterialMap
from hardprobe.probing.approach import cloud_spread
from hardprobe.probing.protocol import ProbeProtocol
from hardprobe.probing.records import MEASURED_STATUSES, ProbeResult, ProbeTarget, usable

#: GP backends: the fast exact engine and the plain scikit-learn reference.
ENGINES = {"fast": IncrementalGp, "sklearn": SklearnGp}

#: Size of the fixed subset of the cloud the ``ivr`` rules integrate the variance over.
INTEGRATION_POINTS = 64

#: Extra random starts of GP2's hyperparameter search per fit.
HARDNESS_RESTARTS = 0

#: Side (m) of the x-y cells GP1's raw top points are pooled in (``height_bin``). 3 mm is far
#: under GP1's fitted length scale (tens of mm): on the raw steak its posterior at E1 stays within
#: 0.01 um (mean) and 1e-9 (std, relative) of the exact one, and the planner's start falls from
#: ~2.8 to ~0.8 CPU s (issue 13, docs/measurements.md).
HEIGHT_BIN = 0.003

#: Fewest top-surface points GP1 is willing to start from.
MIN_TOP_POINTS = 3


@dataclass(frozen=True)
class Measurement:
    """One answered target: what came back and whether it was learned from."""

    target: ProbeTarget
    contact_point: np.ndarray | None
    hardness: float
    used: bool


def _keep_off_the_edges(
    cloud: np.ndarray, directions: Sequence[str | None], inset: float, table_z: float
) -> list[str | None]:
    """Phase-2 directions only where the pressed ball stays ``inset`` from every edge of the
    face it presses, as E1 for ``z-``; other points become unprobeable.

    - ``z-``: the target is ``inset`` inside the outline.
    - lateral: the target is ``inset`` below the top (the highest cloud point within
      ``inset`` of it in x-y) and above the table, and the face goes on ``inset`` to both
      sides (the points ``inset`` into the object and ``inset`` along the face either way are
      inside the outline).

    Near a free edge the material under the ball has less depth (in the hydroelastic model,
    a smaller pressure field), so the press there measures the edge, not the material: with
    the ideal probe on the raw steak, 0.032 N/mm 2.5 mm from a side face against 0.066 N/mm
    from 6 mm in. A ball on the rim also slides off (rim probes read 0 to 0.01 N/mm).
    """
    outline = object_outline(cloud)
    near_rim = distance_to_outline(cloud[:, :2], outline) < inset
    lateral = np.array([d is not None and d != "z-" for d in directions], dtype=bool)
    keep = np.ones(len(directions), dtype=bool)
    if np.any(lateral):
        idx = np.flatnonzero(lateral)
        p = cloud[idx]
        tree = cKDTree(cloud[:, :2])
        top = np.array([cloud[nb, 2].max() for nb in tree.query_ball_point(p[:, :2], inset)])
        d_xy = np.array([direction_vector(directions[i])[:2] for i in idx])
        along = np.column_stack([-d_xy[:, 1], d_xy[:, 0]])
        inward = p[:, :2] + inset * d_xy
        sides = points_in_outline(inward + inset * along, outline) & points_in_outline(
            inward - inset * along, outline
        )
        keep[idx] = (p[:, 2] <= top - inset) & (p[:, 2] >= table_z + inset) & sides
    return [
        None if d is None or (d == "z-" and rim) or not ok else d
        for d, rim, ok in zip(directions, near_rim, keep, strict=True)
    ]


def farthest_points(points: np.ndarray, k: int) -> np.ndarray:
    """Indices of min(k, n) of the (n, 3) points, spread evenly in 3-D: farthest-point sampling
    from the point nearest the centroid (deterministic; ties to the lowest index)."""
    k = min(k, points.shape[0])
    chosen = [int(np.argmin(np.linalg.norm(points - points.mean(axis=0), axis=1)))]
    gap = np.linalg.norm(points - points[chosen[0]], axis=1)
    for _ in range(k - 1):
        chosen.append(int(np.argmax(gap)))
        gap = np.minimum(gap, np.linalg.norm(points - points[chosen[-1]], axis=1))
    return np.array(chosen, dtype=int)


def surface_point(result: ProbeResult) -> np.ndarray | None:
    """The object's surface point a probe found (W, m): its contact point at the force threshold
    moved back along the probe direction by the penetration the controller estimated from the
    curve (``extra["penetration_mm"]``, extrapolated to zero force); the contact point as it is
    when there is no estimate."""
    if result.contact_point is None:
        return None
    depth = result.extra.get("penetration_mm")
    if depth is None or not np.isfinite(depth):
        return result.contact_point
    return result.contact_point - 1e-3 * float(depth) * direction_vector(result.target.direction)


def lognormal_median_std(mu: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Median and std of exp(X) for X ~ N(mu, s^2)."""
    return np.exp(mu), np.exp(mu + 0.5 * s**2) * np.sqrt(np.expm1(s**2))


def _validated_cloud(cloud: np.ndarray) -> np.ndarray:
    points = getattr(cloud, "points", cloud)
    c = np.array(points, dtype=float)
    if c.ndim != 2 or c.shape[1] != 3:
        raise ValueError(f"cloud must be an (n, 3) array of points (m), got shape {c.shape}")
    if c.shape[0] == 0:
        raise ValueError("cloud is empty")
    bad = int(np.count_nonzero(~np.all(np.isfinite(c), axis=1)))
    if bad:
        raise ValueError(
            f"cloud has {bad} rows with NaN or infinite coordinates; drop them first "
            "(hardprobe.perception.segment_object does)"
        )
    return c


def _validated_directions(directions: Sequence[str | None], n: int) -> np.ndarray:
    dirs = np.array(list(directions), dtype=object)
    if dirs.shape != (n,):
        raise ValueError(f"directions must have one entry per cloud point ({n}), got {dirs.shape}")
    unknown = {d for d in dirs if d is not None and d not in DIRECTION_NAMES}
    if unknown:
        raise ValueError(f"unknown probe directions {sorted(unknown)}; expected {DIRECTION_NAMES}")
    return dirs


HARDNESS_Z_FLOORS = ("lateral",)
"""Values of :class:`TwoLayerGpPlanner`'s ``hardness_z_floor`` (besides None)."""

HARDNESS_INPUTS = ("contact", "target")
"""Values of :class:`TwoLayerGpPlanner`'s ``hardness_inputs``."""

HARDNESS_MAP_MODELS = ("gp2", "two_material")
"""Values of :class:`TwoLayerGpPlanner`'s ``hardness_map_model``: GP2's posterior, or the
two-material map of :mod:`hardprobe.planning.two_material` (GP2's unless GP2's fit explains
a step between two materials as noise)."""


class TwoLayerGpPlanner:
    """Plans ``num1`` GP1 probes, then ``num2`` GP2 probes, one target at a time.

    Args:
        cloud: the raw object cloud T0, (n, 3) in the world frame (m), or an object with
            ``.points`` (and then ``.normals`` is used when present).
        num1, num2: probe budgets of the two layers.
        strategy: one of ``STRATEGIES`` (:mod:`hardprobe.planning.strategies`); default
            ``DEFAULT_STRATEGY``. ``paper`` is Algorithm 1's rule.
        seed: seeds GP1's kernel subsample, GP2's optimiser and ``random``.
        normals: (n, 3) outward normals of the cloud, or None to estimate them.
        spacing: grid step of E1 (m).
        edge_inset: E1 and the phase-2 candidates keep this far from the edges of the face
            they press (m), so a probe measures the material, not the edge; default the
            protocol's ``edge_inset_m`` (ball radius + press depth).
        protocol: the probe protocol the targets are pressed with (default ``ProbeProtocol()``).
        exploration_xy: (m, 2) E1 to use instead of :func:`exploration_space`'s.
        directions: one direction (or None) per cloud point instead of
            :func:`choose_directions`'s.
        direction_options: keyword arguments for :func:`choose_directions`.
        height_kernel: a fitted GP1 kernel (e.g. another planner's :attr:`height_kernel`)
            to skip learning one.
        probe_noise: std of a probed height (m).
        max_kernel_points: GP1's kernel is learned on at most this many top points.
        relearn_every: GP2 probes between hyperparameter re-fits.
        stop_height_std, stop_log_hardness_std: the stopping rule's thresholds, or None.
        travel: travel-time model of the ``travel`` strategy.
        xy_tolerance: a ``z-`` contact within this of its target in x-y (m) is taken at
            the target's x-y, which makes GP1's update O(n m) instead of O(n^2).
        engine: ``fast`` (exact incremental engine) or ``sklearn`` (reference refits).
        hardness_kernel: GP2's covariance, ``rbf`` (the paper's) or ``matern52``, both with
            per-axis length scales in the cloud's principal axes.
        integration_points: size of the cloud subset the ``ivr`` rules integrate the
            variance over (default ``INTEGRATION_POINTS``).
        hardness_restarts: extra random starts of GP2's marginal-likelihood search per fit
            (the best likelihood is kept).
        hardness_length_floor: GP2's shortest length scale (m) along the principal axes
            (major, minor horizontal, z): one value for every axis or three; None (the
            default) keeps the data-derived lower bound alone.
        height_bin: GP1's raw top points are pooled in x-y cells of this side (m) before its
            posterior is factored (:class:`~hardprobe.planning.layers.HeightLayer`'s
            ``bin_size``; default ``HEIGHT_BIN``); None factors every point.
        hardness_inputs: where GP2 puts a probe's reading, one of ``HARDNESS_INPUTS``.
            ``contact`` (the default): at the penetration-corrected contact point p_WC (m,
            world frame). ``target``: at the contact with its coordinate along the probe line
            replaced by the target's, i.e. p_WC - ((p_WC - p_WT) . d) d for the target point
            p_WT (m, world frame; the cloud point, or E1 at GP1's mean height, the planner
            chose) and the unit probe direction d. The contact's depth along d comes out of
            the same press as the reading (soft pads read deeper than hard inclusions: 20.3
            against 19.3 mm on the phantom, whose top is at 20.0 mm), so with ``contact`` GP2
            can learn hardness from the height; the target lies on the surface the map is
            predicted on. GP1, the refined cloud and the map's T2 keep the contact either way.
        feature_radius: radius (m, in x-y) of the smallest feature on the top surface (e.g. a
            phantom's inclusion) the exploration must not miss, or None (the default: off).
            With a ``hybrid`` strategy, the space-filling turns of both phases (not the
            boundary turns) first take the nodes of a hexagonal lattice of covering radius
            ``feature_radius`` (spacing sqrt(3) ``feature_radius``) over the ``z-`` candidates
            at least ``feature_radius`` inside the object's outline, where such a feature's
            centre can lie (:func:`~hardprobe.planning.strategies.covering_lattice`), each
            pressed at the eligible ``z-`` candidate nearest it: of the open nodes' candidates
            the one the strategy's space-filling rule scores best (``ivr``; the std for
            ``hybrid``; the node nearest the centroid before GP2 has data); once every node
            has a probe within ``feature_radius / 2`` the strategy's own rule takes over.
            So every feature at least this large, anywhere on the top, gets a probe within
            ``feature_radius`` of its centre if the budget covers the lattice: about
            (top area) / (2.6 ``feature_radius``^2) probes, 31 for 10 mm on the palpation
            phantom (its ``z-`` candidates 10 mm inside the outline). It spends the probes
            on the top: on the steaks (whose error is at the sides and seams) it is worse.
        hardness_warm_start: GP2's hyperparameter fits after the first also start from the
            previous fit and keep the larger marginal likelihood
            (:class:`~hardprobe.planning.layers.HardnessLayer`'s ``warm_start``); off by
            default.
        hardness_noise_max: the largest white-noise std GP2 may fit, in ln k (natural-log
            units; 0.1 is a reading's 10 % repeatability), or None (the default: up to the
            probes' whole spread) (:class:`~hardprobe.planning.layers.HardnessLayer`'s
            ``noise_max``).
        hardness_noise_refit: GP2's fits whose white-noise std exceeds this (ln k) are
            refitted with the noise bounded by it; the others are kept as they are, or None
            (the default) (:class:`~hardprobe.planning.layers.HardnessLayer`'s
            ``noise_refit``).
        hardness_extra_start: a second start of GP2's search, ``short`` (short length scales,
            a small noise), or None (the default: the fixed start only) (``extra_start``).
        hardness_z_floor: a lower bound on GP2's z length scale taken from the cloud, or None
            (the default: none beyond ``hardness_length_floor`` and the data-derived bound).
            ``lateral``: the vertical span (m, world z) of the phase-2 lateral candidates,
            at most ``edge_inset``; 0 without lateral candidates. Only lateral probes at
            different heights of a face show how ln k varies along z, and no design can
            show a variation faster than their span; below the lowest of them (the band of
            ``edge_inset`` over the table, where no lateral probe may press) the map is
            extrapolated, and a z length scale on the spacing floor returns it to the
            probes' median there (the winding tube's bend, issue 12 round 8). On an object
            with (almost) no lateral candidates, such as a tray with a package standing 5 mm
            proud (14 lateral candidates over 1 mm), the floor stays at the data's own.
        hardness_map_model: what :meth:`predict_hardness` and :meth:`hardness_map` (the map the
            user gets and the benchmark scores) return, one of ``HARDNESS_MAP_MODELS``:
            ``gp2`` (the default), GP2's posterior; ``two_material``, where the probes show a
            base material and a harder one and GP2's fit explains the step between them as
            noise, the mixture of the two materials' GPs by where a GP on the probes' labels
            puts the hard one (:class:`~hardprobe.planning.two_material.TwoMaterialMap`),
            else GP2's. The acquisition keeps GP2 either way, so the probes are the same.
    """

    def __init__(
        self,
        cloud: np.ndarray,
        num1: int = 10,
        num2: int = 30,
        strategy: str = DEFAULT_STRATEGY,
        seed: int = 0,
        *,
        normals: np.ndarray | None = None,
        spacing: float = 0.005,
        edge_inset: float | None = None,
        protocol: ProbeProtocol | None = None,
        exploration_xy: np.ndarray | None = None,
        directions: Sequence[str | None] | None = None,
        direction_options: Mapping | None = None,
        height_kernel: Kernel | None = None,
        probe_noise: float = 2e-4,
        max_kernel_points: int = 500,
        relearn_every: int = 5,
        stop_height_std: float | None = None,
        stop_log_hardness_std: float | None = None,
        travel: TravelModel | None = None,
        xy_tolerance: float = 1e-4,
        engine: str = "fast",
        hardness_kernel: str = "rbf",
        integration_points: int = INTEGRATION_POINTS,
        hardness_restarts: int = HARDNESS_RESTARTS,
        hardness_length_floor: float | Sequence[float] | None = None,
        height_bin: float | None = HEIGHT_BIN,
        hardness_inputs: str = "contact",
        feature_radius: float | None = None,
        hardness_warm_start: bool = False,
        hardness_noise_max: float | None = None,
        hardness_z_floor: str | None = None,
        hardness_noise_refit: float | None = None,
        hardness_extra_start: str | None = None,
        hardness_map_model: str = "gp2",
    ) -> None:
        if (
            isinstance(integration_points, bool)
            or not isinstance(integration_points, int | np.integer)
            or integration_points < 1
        ):
            raise ValueError(
                f"integration_points must be an integer >= 1, got {integration_points!r}"
            )
        for name, value in (
            ("num1", num1),
            ("num2", num2),
            ("hardness_restarts", hardness_restarts),
        ):
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
                raise ValueError(f"{name} must be a non-negative integer, got {value!r}")
        if num1 + num2 == 0:
            raise ValueError("num1 + num2 must be at least 1")
        if hardness_inputs not in HARDNESS_INPUTS:
            raise ValueError(
                f"unknown hardness_inputs {hardness_inputs!r}; expected one of {HARDNESS_INPUTS}"
            )
        self.hardness_inputs = hardness_inputs
        if hardness_map_model not in HARDNESS_MAP_MODELS:
            raise ValueError(
                f"unknown hardness_map_model {hardness_map_model!r}; expected one of "
                f"{HARDNESS_MAP_MODELS}"
            )
        self.hardness_map_model = hardness_map_model
        if strategy not in STRATEGIES:
            raise ValueError(f"unknown strategy {strategy!r}; expected one of {STRATEGIES}")
        if engine not in ENGINES:
            raise ValueError(f"unknown engine {engine!r}; expected one of {tuple(ENGINES)}")
        for name, value in (
            ("stop_height_std", stop_height_std),
            ("stop_log_hardness_std", stop_log_hardness_std),
            ("height_bin", height_bin),
        ):
            if value is not None and not value > 0.0:
                raise ValueError(f"{name} must be > 0 or None, got {value}")
        if feature_radius is not None and not (
            np.isfinite(feature_radius) and feature_radius > 0.0
        ):
            raise ValueError(
                f"feature_radius must be a length > 0 (m) or None, got {feature_radius}"
            )
        self.feature_radius = None if feature_radius is None else float(feature_radius)
        if hardness_length_floor is not None:
            floor = np.asarray(hardness_length_floor, dtype=float).reshape(-1)
            if floor.size == 1:
                floor = np.repeat(floor, 3)
            if floor.size != 3 or not np.all(np.isfinite(floor) & (floor >= 0.0)):
                raise ValueError(
                    "hardness_length_floor must be one or three finite lengths >= 0 (m), "
                    f"got {hardness_length_floor!r}"
                )
            hardness_length_floor = floor
        if normals is None:
            normals = getattr(cloud, "normals", None)
        self._cloud = _validated_cloud(cloud)
        n = self._cloud.shape[0]
        if normals is not None:
            normals = np.asarray(normals, dtype=float)
            if normals.shape != (n, 3) or not np.all(np.isfinite(normals)):
                raise ValueError(f"normals must be a finite ({n}, 3) array, got {normals.shape}")
        self.num1, self.num2, self.strategy, self.seed = int(num1), int(num2), strategy, seed
        self._stop = {1: stop_height_std, 2: stop_log_hardness_std}
        self._travel = travel if travel is not None else TravelModel()
        self._xy_tolerance = xy_tolerance
        self._rng = np.random.default_rng(seed)
        backend = ENGINES[engine]

        _, first_rows = np.unique(self._cloud, axis=0, return_index=True)
        self._first = np.zeros(n, dtype=bool)
        self._first[first_rows] = True
        if first_rows.size < n:
            warnings.warn(
                f"cloud has {n - first_rows.size} duplicate points; only their first "
                "occurrence is used as a candidate or training point",
                stacklevel=2,
            )
        self._top = self._first & top_surface_mask(self._cloud, normals)
        if np.count_nonzero(self._top) < MIN_TOP_POINTS:
            raise ValueError(
                f"the cloud has {np.count_nonzero(self._top)} top-surface points; GP1 needs "
                f"at least {MIN_TOP_POINTS}"
            )
        options = dict(direction_options or {})
        if edge_inset is None:
            edge_inset = (protocol if protocol is not None else ProbeProtocol()).edge_inset_m
        if not (np.isfinite(edge_inset) and edge_inset >= 0.0):
            raise ValueError(f"edge_inset must be a finite distance >= 0 (m), got {edge_inset}")
        self.edge_inset = float(edge_inset)
        if exploration_xy is None:
            exploration_xy = exploration_space(self._cloud, spacing, inset=edge_inset)
        self._e1 = np.asarray(exploration_xy, dtype=float).reshape(-1, 2)
        if not np.all(np.isfinite(self._e1)):
            raise ValueError("exploration_xy contains NaN or infinite values")
        self._scaler = InputScaler.from_cloud(self._cloud)
        self._gp1 = HeightLayer(
            self._cloud[self._top],
            self._scaler,
            self._e1,
            kernel=height_kernel,
            probe_noise=probe_noise,
            max_kernel_points=max_kernel_points,
            seed=seed,
            backend=backend,
            bin_size=height_bin,
        )
        z1 = self._gp1.candidate_mean_std()[0]
        dirs1 = choose_directions(np.column_stack([self._e1, z1]), self._cloud, normals, **options)
        self._ok1 = np.array([d == "z-" for d in dirs1], dtype=bool)
        if directions is None:
            directions = choose_directions(self._cloud, self._cloud, normals, **options)
            table_z = float(options.get("table_z", 0.0))
            directions = _keep_off_the_edges(self._cloud, directions, edge_inset, table_z)
        self._dirs2 = _validated_directions(directions, n)
        self._ok2 = self._first & np.array([d is not None for d in self._dirs2], dtype=bool)
        if not (np.any(self._ok1) and num1) and not (np.any(self._ok2) and num2):
            raise ValueError(
                "no probeable candidate: E1 has no valid z- point and every cloud point is "
                "unprobeable (or its layer has no budget)"
            )
        if num2 and not np.any(self._ok2):
            warnings.warn(
                "every cloud point is unprobeable: phase 2 will end at once", stacklevel=2
            )
        if hardness_z_floor is not None:
            if hardness_z_floor not in HARDNESS_Z_FLOORS:
                raise ValueError(
                    f"unknown hardness_z_floor {hardness_z_floor!r}; expected one of "
                    f"{HARDNESS_Z_FLOORS} or None"
                )
            lateral = self._ok2 & np.array([d not in (None, "z-") for d in self._dirs2], bool)
            span = float(np.ptp(self._cloud[lateral, 2])) if np.any(lateral) else 0.0
            z_floor = np.array([0.0, 0.0, min(self.edge_inset, span)])
            hardness_length_floor = (
                z_floor
                if hardness_length_floor is None
                else np.maximum(hardness_length_floor, z_floor)
            )
        self.hardness_length_floor = hardness_length_floor
        self._gp2 = HardnessLayer(
            self._scaler,
            self._cloud,
            relearn_every=relearn_every,
            seed=seed,
            n_restarts=int(hardness_restarts),
            backend=backend,
            kernel=hardness_kernel,
            length_floor=hardness_length_floor,
            warm_start=hardness_warm_start,
            noise_max=hardness_noise_max,
            noise_refit=hardness_noise_refit,
            extra_start=hardness_extra_start,
        )
        self._two_material = TwoMaterialMap(seed) if hardness_map_model == "two_material" else None
        self._refined = RefinedCloud(self._cloud)
        self._lattice = np.zeros((0, 2))
        if self.feature_radius is not None:
            from_above = self._ok2 & (self._dirs2 == "z-")
            xy = self._cloud[from_above, :2] if np.any(from_above) else self._e1[self._ok1]
            inner = distance_to_outline(xy, object_outline(self._cloud)) >= self.feature_radius
            self._lattice = covering_lattice(
                xy[inner] if np.any(inner) else xy, self.feature_radius
            )
        firsts = np.flatnonzero(self._first)
        self._integration = firsts[farthest_points(self._cloud[firsts], int(integration_points))]
        top_rows = np.flatnonzero(self._top)
        self._e1_rows = top_rows[cKDTree(self._cloud[top_rows, :2]).query(self._e1)[1]]
        self._probed1 = np.zeros(self._e1.shape[0], dtype=bool)
        self._probed2 = np.zeros(n, dtype=bool)
        self._measurements: list[Measurement] = []
        self._counts = {1: 0, 2: 0}
        self._stop_reasons: dict[int, str | None] = {1: None, 2: None}
        self._phase: int | None = 1
        self._pending: tuple[ProbeTarget, int] | None = None

    @property
    def height_kernel(self) -> Kernel:
        """GP1's fitted kernel (scaled units), reusable as ``height_kernel`` of another planner."""
        return self._gp1.kernel

    @property
    def phase(self) -> int | None:
        """The layer of the pending or next target, None when done."""
        self.next_target()
        return self._phase

    @property
    def done(self) -> bool:
        return self.next_target() is None

    @property
    def measurements(self) -> tuple[Measurement, ...]:
        return tuple(self._measurements)

    @property
    def stop_reasons(self) -> dict[int, str | None]:
        """Why each phase ended: ``budget``, ``exhausted``, ``stop_std``, or None if running."""
        return dict(self._stop_reasons)

    @property
    def exploration_xy(self) -> np.ndarray:
        """E1, (m, 2) (m): GP1's candidates, including those not valid for ``z-``."""
        return self._e1.copy()

    @property
    def directions(self) -> np.ndarray:
        """(n,) probe direction of each cloud point (None = unprobeable)."""
        return self._dirs2.copy()

    @property
    def top_surface(self) -> np.ndarray:
        """(n,) bool: cloud points that are GP1 training rows (first occurrences on top)."""
        return self._top.copy()

    def candidate_mask(self, phase: int) -> np.ndarray:
        """Candidates a layer may ever propose: (m,) over E1 for phase 1 (valid for ``z-``),
        (n,) over the cloud for phase 2 (probeable first occurrences)."""
        if phase not in (1, 2):
            raise ValueError(f"phase must be 1 or 2, got {phase}")
        return (self._ok1 if phase == 1 else self._ok2).copy()

    @property
    def candidate_counts(self) -> dict[int, int]:
        """How many candidates each layer has before any probe (see :meth:`candidate_mask`)."""
        return {1: int(np.count_nonzero(self._ok1)), 2: int(np.count_nonzero(self._ok2))}

    def _probed_points(self) -> np.ndarray:
        return np.array([m.target.point for m in self._measurements]).reshape(-1, 3)

    def _previous(self) -> tuple[np.ndarray, str] | None:
        if not self._measurements:
            return None
        last = self._measurements[-1].target
        return last.point, last.direction

    def _stopped(self, phase: int, latent: np.ndarray, eligible: np.ndarray) -> bool:
        threshold = self._stop[phase]
        return threshold is not None and float(latent[eligible].max()) < threshold

    def _propose(self) -> tuple[ProbeTarget, int] | str:
        """The phase's next target and candidate index, or why the phase ends."""
        phase = self._phase
        budget = self.num1 if phase == 1 else self.num2
        if self._counts[phase] >= budget:
            return "budget"
        eligible = self._ok1 & ~self._probed1 if phase == 1 else self._ok2 & ~self._probed2
        if not np.any(eligible):
            return "exhausted"
        posterior = None
        if phase == 1:
            z, std, latent = self._gp1.candidate_mean_std()
            height_std = std
            positions = np.column_stack([self._e1, z])
            directions = np.full(self._e1.shape[0], "z-", dtype=object)
            if self.strategy in HARDNESS_PHASE1:
                std, posterior = None, None
                if self._gp2.n_train:
                    rows = self._e1_rows
                    mean2, std2, _ = self._gp2.candidate_mean_std()
                    std = std2[rows]
                    posterior = self._posterior(mean2, std2, rows)
        else:
            std = latent = height_std = None
            if self._gp2.n_train:
                mean, std, latent = self._gp2.candidate_mean_std()
                if self.strategy in PHASE2_RULES:
                    posterior = self._posterior(mean, std, None)
            positions = np.array(self._refined.points)
            directions = self._dirs2
        if latent is not None and self._stopped(phase, latent, eligible):
            return "stop_std"
        j = self._lattice_turn(posterior, positions, directions, eligible)
        if j is None:
            j = pick(
                self.strategy,
                std=std,
                posterior=posterior,
                eligible=eligible,
                positions=positions,
                directions=directions,
                probed=self._probed_points(),
                previous=self._previous(),
                rng=self._rng,
                travel=self._travel,
            )
        target = ProbeTarget(
            index=len(self._measurements),
            phase=phase,
            point=positions[j],
            direction=str(directions[j]),
            cloud_index=None if phase == 1 else j,
            surface_std=self._surface_std(phase, j, positions[j], str(directions[j]), height_std),
        )
        return target, j

    def _lattice_turn(
        self,
        posterior: Posterior | None,
        positions: np.ndarray,
        directions: np.ndarray,
        eligible: np.ndarray,
    ) -> int | None:
        """The ``feature_radius`` lattice's next candidate on a ``hybrid`` strategy's
        space-filling turn, or None (no lattice, a boundary turn, or every node covered)."""
        if self._lattice.shape[0] == 0 or self.strategy not in HARDNESS_PHASE1:
            return None
        if boundary_turn(posterior):
            return None
        from_above = eligible & (directions == "z-")
        score = None
        if posterior is not None:
            score = posterior.std if self.strategy == "hybrid" else phase2_score("ivr", posterior)
        return lattice_pick(
            self._lattice,
            self.feature_radius,
            positions,
            from_above,
            self._probed_points(),
            score,
        )

    def _posterior(self, mean: np.ndarray, std: np.ndarray, rows: np.ndarray | None) -> Posterior:
        """GP2's posterior at the candidates (the cloud, or the cloud ``rows`` nearest E1),
        from its (n,) ``mean`` and ``std`` over the cloud."""
        low, high = self._gp2.probed_range()

        def covariance(
            r: np.ndarray, keep: bool = True, columns: np.ndarray | None = None
        ) -> np.ndarray:
            if rows is not None:
                columns = rows if columns is None else rows[columns]
            return self._gp2.covariance(r, keep=keep, columns=columns)

        return Posterior(
            mean if rows is None else mean[rows],
            std if rows is None else std[rows],
            0.5 * (low + high),
            covariance,
            self._integration,
            base=self._gp2.probed_median(),
            high=high,
            probes=len(self._measurements),
            cloud_mean=None if rows is None else mean,
            cloud_std=None if rows is None else std,
        )

    def _surface_std(self, phase: int, j: int, point, direction: str, std) -> float | None:
        """Std (m) of a target's expected surface along its direction: GP1's predictive std
        for ``z-`` (at E1 in phase 1), the cloud's spread about it for lateral targets."""
        if phase == 1:
            return float(std[j])
        if direction == "z-":
            return float(self._gp1.predict(np.asarray(point, dtype=float)[None, :2])[1][0])
        return cloud_spread(self._cloud, point, direction_vector(direction))

    def next_target(self) -> ProbeTarget | None:
        """The pending target (the same until it is answered), or the next one; None when done."""
        while self._pending is None and self._phase is not None:
            proposal = self._propose()
            if isinstance(proposal, str):
                self._stop_reasons[self._phase] = proposal
                if self._phase == 1:
                    self._gp1.release_candidates()
                self._phase = 2 if self._phase == 1 else None
            else:
                self._pending = proposal
        return None if self._pending is None else self._pending[0]

    def add_measurement(
        self,
        measurement: ProbeTarget | ProbeResult,
        contact_point: np.ndarray | None = None,
        hardness: float | None = None,
    ) -> bool:
        """Absorb the answer to the pending target; returns whether it became training data.

        Pass a :class:`ProbeResult`, or the target with its contact point p_WC (m) and
        hardness (N/mm).
        """
        if isinstance(measurement, ProbeResult):
            if contact_point is not None or hardness is not None:
                raise ValueError("pass either a ProbeResult or (target, contact_point, hardness)")
            target, status = measurement.target, measurement.status
            contact_point, hardness = measurement.contact_point, measurement.hardness_n_per_mm
            failed = status not in MEASURED_STATUSES
            contact_point = surface_point(measurement)
        elif isinstance(measurement, ProbeTarget):
            target, status, failed = measurement, "ok", False
        else:
            raise ValueError(
                f"expected a ProbeResult or ProbeTarget, got {type(measurement).__name__}"
            )
        pending = self.next_target()
        if pending is None:
            raise ValueError("the planner is done; there is no pending target")
        if target.index != pending.index or target.phase != pending.phase:
            raise ValueError(
                f"measurement answers target {target.index} (phase {target.phase}) but the "
                f"pending target is {pending.index} (phase {pending.phase})"
            )
        j = self._pending[1]
        contact = None if contact_point is None else np.asarray(contact_point, dtype=float)
        if contact is not None and (contact.shape != (3,) or not np.all(np.isfinite(contact))):
            contact = None
        k = float("nan") if hardness is None else float(hardness)
        used = usable(status, contact, k)
        if not used and not failed:
            warnings.warn(
                f"probe {target.index} (status {status}) has no usable contact point or a "
                f"non-positive/NaN hardness ({k}); recorded as probed, not learned from",
                stacklevel=2,
            )
        if used:
            self._learn(pending, j, contact, k)
        (self._probed1 if pending.phase == 1 else self._probed2)[j] = True
        self._counts[pending.phase] += 1
        self._measurements.append(Measurement(pending, contact, k, used))
        self._pending = None
        return used

    def _learn(self, target: ProbeTarget, j: int, contact: np.ndarray, hardness: float) -> None:
        if target.phase == 1:
            if np.linalg.norm(contact[:2] - target.point[:2]) <= self._xy_tolerance:
                self._gp1.add_at_candidate(j, contact[2])
            else:
                self._gp1.add(contact[:2], contact[2])
        else:
            self._refined.apply_probe(j, target.direction, contact)
            if target.direction == "z-":
                self._gp1.add(contact[:2], contact[2], lazy=True)
        if self.hardness_inputs == "target":
            d = direction_vector(target.direction)
            contact = contact - float(np.dot(contact - target.point, d)) * d
        self._gp2.add(contact, hardness)

    def predict_hardness(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lognormal median and std of hardness (N/mm) at (m, 3) points p_W (m): of GP2's
        posterior, or of the two-material map's ln k (``hardness_map_model``)."""
        p = np.asarray(points, dtype=float)
        if p.ndim != 2 or p.shape[1] != 3 or not np.all(np.isfinite(p)):
            raise ValueError(f"points must be a finite (m, 3) array, got shape {p.shape}")
        if self._two_material_fitted():
            low, high = self._gp2.probed_range()
            mu, s = self._two_material.predict(self._gp2.scaler.xyz(p), low, high)
        else:
            mu, s = self._gp2.predict(p)
        return lognormal_median_std(mu, s)

    def _two_material_fitted(self) -> bool:
        """Whether the map is the two-material one now (fitting it to new probes first)."""
        if self._two_material is None or not self._gp2.n_train:
            return False
        X, y = self._gp2.training_set()
        return self._two_material.fit(X, y, self._gp2.length_bounds, self._gp2.noise_std())

    @property
    def material_split(self) -> MaterialSplit | None:
        """The base and hard materials of the ``two_material`` map (ln k levels, natural-log
        N/mm), or None when the map is GP2's (one material, a step GP2 resolves, or ``gp2``)."""
        return self._two_material.split if self._two_material_fitted() else None

    def predict_height(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """GP1's top-surface height mean and predictive std (m) at (m, 2) points xy (m)."""
        q = np.asarray(xy, dtype=float)
        if q.ndim != 2 or q.shape[1] != 2 or not np.all(np.isfinite(q)):
            raise ValueError(f"xy must be a finite (m, 2) array, got shape {q.shape}")
        return self._gp1.predict(q)

    def hardness_map(self, refine_top: bool = True) -> HardnessMap:
        """T2 and the predicted hardness over the refined cloud (see :class:`HardnessMap`).

        With ``refine_top`` the unprobed top-surface points take GP1's mean height.
        """
        points = np.array(self._refined.points)
        explored = np.array(self._refined.measured)
        if refine_top:
            rows = self._top & ~explored
            points[rows, 2] = self._gp1.predict(points[rows, :2], return_std=False)[0]
        used = [m for m in self._measurements if m.used]
        phase1 = np.array([m.contact_point for m in used if m.target.phase == 1]).reshape(-1, 3)
        points = np.concatenate([points, phase1])
        explored = np.concatenate([explored, np.ones(phase1.shape[0], dtype=bool)])
        if self._gp2.n_train:
            hardness, hardness_std = self.predict_hardness(points)
        else:
            hardness = hardness_std = np.full(points.shape[0], np.nan)
        t2 = np.array([np.append(m.contact_point, m.hardness) for m in used]).reshape(-1, 4)
        return HardnessMap(
            t2=t2,
            t2_phase=np.array([m.target.phase for m in used], dtype=int),
            points=points,
            hardness=hardness,
            hardness_std=hardness_std,
            explored=explored,
        )
