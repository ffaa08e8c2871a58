"""Ground truth from an object's model: its true surface and the ideal probe's hardness on it.

:class:`ObjectGeometry` loads the object's collision geometries into a Drake SceneGraph and
answers signed-distance queries against their union (the minimum over geometries; exact
outside the object, and inside it except within a few mm of an internal seam, where it
underestimates the depth). From that it gives

- :meth:`ObjectGeometry.surface_samples`: points on the outer surface of the union (W, m),
  sampled from each geometry's faces on a grid of ``spacing``, keeping a point only where
  the union is locally a face over the stylus ball's radius (the four points ``BALL_RADIUS``
  away along the face's tangents lie on the surface within ``FLAT_TOLERANCE``) and where it
  is not inside or on another geometry (internal faces). That drops outer edges, where a
  ball slides off, but keeps coplanar seams between regions, which are part of the object.
- :meth:`ObjectGeometry.top_height`: the true top surface z(x, y) by sphere tracing down.
- :meth:`ObjectGeometry.distance`: the unsigned point-to-surface distance.
- :meth:`ObjectGeometry.material_bands`: each surface point's region, and whether the face it
  lies on goes on for the edge inset in every direction (the material) or ends there at a
  free edge or meets another region at an internal seam (the bands).

:func:`evaluation_set` picks the samples that face up (``z-``) or face the camera
(a lateral direction), probes each with :class:`~hardprobe.station.ideal_probe.IdealProbe`
and caches the result under ``cache_dir`` keyed by object file contents and settings.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.geometry import Box, Cylinder
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.framework import DiagramBuilder

from hardprobe.catalogue import resolve_object
from hardprobe.frames import BALL_RADIUS, DIRECTION_NAMES, DIRECTION_VECTORS
from hardprobe.models.objects import ObjectConfig, add_object
from hardprobe.station import load_scenario
from hardprobe.station.ideal_probe import IdealProbe

#: A sample is on a locally flat face when its tangent neighbours are this close to the surface (m).
FLAT_TOLERANCE = 5e-4
#: A sample closer than this to another geometry lies on an internal face (m).
INTERNAL_TOLERANCE = 1e-5
#: Smallest cosine between a sample's inward normal and its probe direction.
MIN_ALIGNMENT = np.cos(np.radians(30.0))
#: A tangent neighbour whose surface normal turns more than this lies past an edge (rad).
BAND_ANGLE = np.radians(45.0)
#: Version of the evaluation-set recipe; part of the cache key.
RECIPE_VERSION = 2


class ObjectGeometry:
    """The true surface of a model: signed distances to the union of its collision geometries.

    Args:
        name: catalogue name or SDF path; the object stands at the world origin (docs/design.md §2).
    """

    def __init__(self, name: str) -> None:
        self.name, self.path = resolve_object(name)
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.0), builder)
        added = add_object(plant, scene_graph, ObjectConfig(name=str(self.path)))
        #: The object's compliant regions (name, modulus, AABB), from its SDF.
        self.regions = added.regions
        plant.Finalize()
        diagram = builder.Build()
        context = diagram.CreateDefaultContext()
        sg_context = scene_graph.GetMyContextFromRoot(context)
        # The QueryObject refers into the context: keep the diagram and context alive with it.
        self._diagram, self._context = diagram, context
        self._query = scene_graph.get_query_output_port().Eval(sg_context)
        inspector = self._query.inspector()
        self._ids = [
            g
            for g in inspector.GetAllGeometryIds()
            if inspector.GetProximityProperties(g) is not None
        ]
        self._shapes = {g: inspector.GetShape(g) for g in self._ids}
        names = [r.name for r in self.regions]
        self._region_of = {
            g: names.index(inspector.GetName(g)) for g in self._ids if inspector.GetName(g) in names
        }
        for g, shape in self._shapes.items():
            if not isinstance(shape, Box | Cylinder):
                raise ValueError(
                    f"{self.path}: geometry {inspector.GetName(g)!r} is a "
                    f"{type(shape).__name__}; surface sampling supports boxes and cylinders"
                )
        self._poses = {g: self._query.GetPoseInWorld(g) for g in self._ids}
        lows, highs = [], []
        for g in self._ids:
            corners = _local_corners(self._shapes[g])
            p = self._poses[g].multiply(corners.T).T
            lows.append(p.min(axis=0))
            highs.append(p.max(axis=0))
        self.aabb_min, self.aabb_max = np.min(lows, axis=0), np.max(highs, axis=0)

    def _distances(self, p_WQ: np.ndarray) -> dict:
        return {
            d.id_G: d.distance
            for d in self._query.ComputeSignedDistanceToPoint(np.asarray(p_WQ, float), np.inf)
        }

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """(m,) signed distance (m) of (m, 3) points p_W to the union (negative inside)."""
        p = _points(points)
        return np.array([min(self._distances(q).values()) for q in p])

    def distance(self, points: np.ndarray) -> np.ndarray:
        """(m,) unsigned point-to-surface distance (m) of (m, 3) points p_W."""
        return np.abs(self.signed_distance(points))

    def top_height(self, xy: np.ndarray, max_iterations: int = 200) -> np.ndarray:
        """(m,) true top-surface height z (m) at (m, 2) points xy, NaN off the footprint.

        Sphere tracing straight down from above the object: each step moves by the
        signed distance, which never overshoots the surface outside the object."""
        q = np.asarray(xy, dtype=float)
        if q.ndim != 2 or q.shape[1] != 2:
            raise ValueError(f"xy must be an (m, 2) array (m), got shape {q.shape}")
        heights = np.full(q.shape[0], np.nan)
        z_start = self.aabb_max[2] + 0.01
        for i, (x, y) in enumerate(q):
            z = z_start
            for _ in range(max_iterations):
                d = min(self._distances([x, y, z]).values())
                if d < 1e-7:
                    heights[i] = z
                    break
                z -= d
                if z < self.aabb_min[2] - 1e-3:
                    break
        return heights

    def region(self, points: np.ndarray) -> np.ndarray:
        """(m,) index into :attr:`regions` of the geometry nearest each point (m, 3) p_W."""
        p = _points(points)
        out = np.empty(p.shape[0], dtype=int)
        for i, q in enumerate(p):
            d = self._distances(q)
            out[i] = self._region_of[min(d, key=lambda g: abs(d[g]))]
        return out

    def material_bands(
        self, points: np.ndarray, normals: np.ndarray, inset: float, angles: int = 8
    ) -> MaterialBands:
        """Which surface points are material, and which lie in a free-edge or seam band.

        Around each point p (outward normal n) the points at ``inset`` and ``inset / 2`` along
        ``angles`` tangent directions are projected onto the union's surface. The point is in
        the *edge* band when a projection's normal turns more than ``BAND_ANGLE`` from n (the
        face ends: a free edge, or a concave corner with another geometry), in the *seam* band
        when a projection lies on another region's geometry, and *material* otherwise. Curved
        faces (the tube) stay material while they turn less than ``BAND_ANGLE`` over the inset.
        """
        p, n = _points(points), _points(normals)
        region = self.region(p)
        edge = np.zeros(p.shape[0], dtype=bool)
        seam = np.zeros(p.shape[0], dtype=bool)
        theta = 2 * np.pi * np.arange(angles) / angles
        cos_max = np.cos(BAND_ANGLE)
        for i, (q, nq) in enumerate(zip(p, n, strict=True)):
            t1 = np.cross(nq, [1.0, 0.0, 0.0] if abs(nq[0]) < 0.9 else [0.0, 1.0, 0.0])
            t1 /= np.linalg.norm(t1)
            t2 = np.cross(nq, t1)
            for r in (inset, 0.5 * inset):
                for a in theta:
                    ring = q + r * (np.cos(a) * t1 + np.sin(a) * t2)
                    distances = self._query.ComputeSignedDistanceToPoint(ring, np.inf)
                    nearest = min(distances, key=lambda d: abs(d.distance))
                    inside = [d for d in distances if d.distance < -FLAT_TOLERANCE]
                    if inside or self._region_of[nearest.id_G] != region[i]:
                        seam[i] = True
                    elif float(nearest.grad_W @ nq) < cos_max:
                        edge[i] = True
        return MaterialBands(region, ~(edge | seam), edge & ~seam, seam)

    def surface_samples(self, spacing: float) -> tuple[np.ndarray, np.ndarray]:
        """Points on the union's outer, locally flat surface and their outward normals (W)."""
        if not spacing > 0:
            raise ValueError(f"spacing must be > 0 (m), got {spacing}")
        points, normals = [], []
        for g in self._ids:
            p_G, n_G, t1_G, t2_G = _sample_shape(self._shapes[g], spacing)
            X_WG = self._poses[g]
            R = X_WG.rotation().matrix()
            p_W = X_WG.multiply(p_G.T).T
            n_W, t1_W, t2_W = n_G @ R.T, t1_G @ R.T, t2_G @ R.T
            others = [h for h in self._ids if h != g]
            for p, n, t1, t2 in zip(p_W, n_W, t1_W, t2_W, strict=True):
                d = self._distances(p)
                if others and min(d[h] for h in others) < INTERNAL_TOLERANCE:
                    continue
                neighbours = p + BALL_RADIUS * np.array([t1, -t1, t2, -t2])
                if np.all(np.abs(self.signed_distance(neighbours)) < FLAT_TOLERANCE):
                    points.append(p)
                    normals.append(n)
        return np.array(points).reshape(-1, 3), np.array(normals).reshape(-1, 3)


@dataclass(frozen=True)
class MaterialBands:
    """Labels of surface points (:meth:`ObjectGeometry.material_bands`), all (m,).

    Attributes:
        region: index of the point's region in :attr:`ObjectGeometry.regions`.
        material: at least the inset from every free edge and internal seam.
        edge: within the inset of a free edge (and not of a seam).
        seam: within the inset of an internal seam between regions.
    """

    region: np.ndarray
    material: np.ndarray
    edge: np.ndarray
    seam: np.ndarray


@dataclass(frozen=True)
class EvaluationSet:
    """Where a map is scored: true surface points, how each is probed, its true hardness.

    Attributes:
        points: (m, 3) surface points p_W (m). directions: (m,) probe direction names.
        hardness: (m,) ideal-probe hardness (N/mm), finite and positive.
        normals: (m, 3) outward normals of the true surface.
    """

    points: np.ndarray
    normals: np.ndarray
    directions: np.ndarray
    hardness: np.ndarray

    @property
    def top(self) -> np.ndarray:
        """(m,) bool: points probed from above."""
        return self.directions == "z-"

    def __len__(self) -> int:
        return int(self.points.shape[0])


def probe_direction(normal: np.ndarray) -> str | None:
    """The direction whose motion best opposes an outward normal, or None if none is within
    30 degrees of it (or it is the bottom, which faces the table)."""
    scores = {d: float(-DIRECTION_VECTORS[d] @ normal) for d in DIRECTION_NAMES}
    best = max(scores, key=scores.get)
    return best if scores[best] >= MIN_ALIGNMENT else None


def evaluation_set(
    name: str,
    spacing: float,
    cache_dir: Path | None = None,
    max_points: int | None = None,
    seed: int = 0,
) -> EvaluationSet:
    """The evaluation set of an object: true-surface samples that face up or face the camera.

    Samples lower than one ball radius above the table are dropped (the ball would touch the
    table first), and so are samples where the ideal probe gives no positive hardness (no
    contact, or a falling curve where the ball slides off a narrow face): the protocol cannot
    measure there, and the planner does not learn from such probes either. With
    ``max_points`` a seeded random subset of that size is kept (for tests).
    Cached as ``<cache_dir>/truth_<object>_<key>.npz``.
    """
    _, path = resolve_object(name)
    scenario = load_scenario(data=f"object: {{name: {json.dumps(str(path))}}}")
    settings = {
        "sdf": hashlib.sha256(path.read_bytes()).hexdigest(),
        "spacing": spacing,
        "max_points": max_points,
        "seed": seed,
        "camera": list(scenario.camera_position()),
        "resolution_hint": scenario.ball_resolution_hint,
        "recipe": RECIPE_VERSION,
    }
    key = hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:16]
    cache = None if cache_dir is None else Path(cache_dir) / f"truth_{path.stem}_{key}.npz"
    if cache is not None and cache.is_file():
        data = np.load(cache, allow_pickle=False)
        return EvaluationSet(
            data["points"], data["normals"], data["directions"].astype(object), data["hardness"]
        )
    geometry = ObjectGeometry(str(path))
    points, normals = geometry.surface_samples(spacing)
    camera = np.asarray(scenario.camera_position(), dtype=float)
    directions = np.array([probe_direction(n) for n in normals], dtype=object)
    faces_camera = np.sum(normals * (camera - points), axis=1) > 0.0
    keep = (
        (directions != None)  # noqa: E711 (elementwise on an object array)
        & ((directions == "z-") | faces_camera)
        & (points[:, 2] >= BALL_RADIUS)
    )
    points, normals, directions = points[keep], normals[keep], directions[keep]
    if max_points is not None and points.shape[0] > max_points:
        rows = np.sort(np.random.default_rng(seed).choice(points.shape[0], max_points, False))
        points, normals, directions = points[rows], normals[rows], directions[rows]
    probe = IdealProbe(scenario)
    hardness = np.array(
        [probe.probe(p, d).hardness_n_per_mm for p, d in zip(points, directions, strict=True)]
    )
    ok = np.isfinite(hardness) & (hardness > 0.0)
    result = EvaluationSet(points[ok], normals[ok], directions[ok], hardness[ok])
    if cache is not None:
        cache.parent.mkdir(parents=True, exist_ok=True)
        np.savez(
            cache,
            points=result.points,
            normals=result.normals,
            directions=result.directions.astype(str),
            hardness=result.hardness,
        )
    return result


def _points(points: np.ndarray) -> np.ndarray:
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must be an (m, 3) array (m), got shape {p.shape}")
    return p


def _local_corners(shape) -> np.ndarray:
    if isinstance(shape, Box):
        half = 0.5 * np.array([shape.width(), shape.depth(), shape.height()])
    else:
        half = np.array([shape.radius(), shape.radius(), 0.5 * shape.length()])
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    return signs * half


def _grid(length: float, spacing: float) -> np.ndarray:
    """Centred samples at ``spacing`` strictly inside [-length/2, length/2]."""
    count = max(int(np.floor(length / spacing)), 1)
    return (np.arange(count) - 0.5 * (count - 1)) * spacing


def _sample_shape(shape, spacing: float):
    """Surface samples of a shape in its frame G: points, outward normals, two tangents."""
    rows: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
    if isinstance(shape, Box):
        size = np.array([shape.width(), shape.depth(), shape.height()])
        for axis in range(3):
            a, b = [i for i in range(3) if i != axis]
            ua, ub = _grid(size[a], spacing), _grid(size[b], spacing)
            for sign in (-1.0, 1.0):
                for va in ua:
                    for vb in ub:
                        p = np.zeros(3)
                        p[axis], p[a], p[b] = sign * 0.5 * size[axis], va, vb
                        rows.append((p, sign * np.eye(3)[axis], np.eye(3)[a], np.eye(3)[b]))
    else:
        r, length = shape.radius(), shape.length()
        count = max(int(np.ceil(2 * np.pi * r / spacing)), 8)
        for theta in 2 * np.pi * (np.arange(count) + 0.5) / count:
            n = np.array([np.cos(theta), np.sin(theta), 0.0])
            t = np.array([-np.sin(theta), np.cos(theta), 0.0])
            for z in _grid(length, spacing):
                rows.append((r * n + [0.0, 0.0, z], n, t, np.array([0.0, 0.0, 1.0])))
        for sign in (-1.0, 1.0):
            for x in _grid(2 * r, spacing):
                for y in _grid(2 * r, spacing):
                    if x * x + y * y < r * r:
                        p = np.array([x, y, sign * 0.5 * length])
                        rows.append((p, np.array([0, 0, sign]), np.eye(3)[0], np.eye(3)[1]))
    p, n, t1, t2 = (np.array([row[i] for row in rows], dtype=float) for i in range(4))
    return p, n, t1, t2
