"""Which of the five probe directions can reach a target point (paper Sec. II-C.1).

For a target p* on the object and a direction d (the stylus motion, ``hardprobe.frames``),
the probe is possible when

1. p* lies on a facet that faces the stylus: its outward normal n is within
   ``max_angle_deg`` of -d;
2. the approach corridor is empty: the axis-aligned box that runs from p* back against d,
   ``ball_radius + margin`` wide on each side, holds no cloud point standing in front of
   p*'s own facet. The paper's "tiny bounding box". The facet is the plane through p* with
   normal n, moved to the median offset of p*'s nearest cloud points; a point blocks when
   it stands in front of that plane by more than ``facet_tolerance`` or ``noise_sigmas``
   times the surface noise, whichever is larger. The noise is the neighbours' robust spread
   about the plane (1.4826 MAD), at least the cloud's median spread. Measured from the
   facet rather than from p* along d, the facet's own points (tilted up to the angle
   limit, or a noisy camera surface a few mm thick) do not block it, while a wall or an
   overhang in front still does; a step lower than that tolerance is not seen;
3. for a lateral direction, the ball centre (at p*'s height) stays at least
   ``table_clearance`` above the table's surface plus the ball radius.

Lateral corridors are ``corridor_length`` long. The ``z-`` corridor always reaches the top of
the cloud, because the stylus stem, the load cell and the arm come down from above: a point
under an overhang never gets ``z-``, however high the overhang. ``z-`` is preferred whenever
it is valid; otherwise the lateral direction whose -d is closest to n is chosen, and a point
with no valid direction gets None. All coordinates are in the world frame W (m).
"""

from __future__ import annotations

from itertools import chain

import numpy as np
from scipy.spatial import cKDTree

from hardprobe.frames import BALL_RADIUS, DIRECTION_NAMES, DIRECTION_VECTORS

_Z_MINUS = DIRECTION_NAMES.index("z-")

#: Nearest cloud points that define a target's facet plane and its noise.
FACET_NEIGHBOURS = 40

#: Cloud points sampled to estimate the surface noise floor.
NOISE_SAMPLE = 2000


def _as_points(points: np.ndarray, name: str) -> np.ndarray:
    p = np.asarray(points, dtype=float)
    if p.ndim == 1 and p.shape[0] == 0:
        p = p.reshape(0, 3)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"{name} must have shape (n, 3), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return p


def _unit_rows(v: np.ndarray, name: str) -> np.ndarray:
    norm = np.linalg.norm(v, axis=1)
    if np.any(norm < 1e-12):
        raise ValueError(f"{name} contains zero-length vectors")
    return v / norm[:, None]


def estimate_normals(
    points: np.ndarray,
    cloud: np.ndarray,
    *,
    k: int = 16,
    viewpoint: np.ndarray | None = None,
) -> np.ndarray:
    """Outward unit normals at ``points`` from a PCA of their ``k`` nearest cloud points.

    The normal is the direction of least variance of the neighbourhood, oriented away from
    the cloud's centroid, or towards ``viewpoint`` (e.g. the camera position p_WC, m) when
    given: for a single-view cloud every visible surface faces the camera, which also holds
    on concave parts where "away from the centroid" can point inwards.

    Returns:
        (m, 3) unit normals.
    """
    p = _as_points(points, "points")
    c = _as_points(cloud, "cloud")
    if c.shape[0] < 3:
        raise ValueError(f"need at least 3 cloud points to estimate normals, got {c.shape[0]}")
    if k < 3:
        raise ValueError(f"k must be at least 3, got {k}")
    k = min(k, c.shape[0])
    _, idx = cKDTree(c).query(p, k=k)
    nbrs = c[idx]
    centred = nbrs - nbrs.mean(axis=1, keepdims=True)
    cov = np.einsum("mki,mkj->mij", centred, centred)
    _, vecs = np.linalg.eigh(cov)
    n = vecs[:, :, 0]
    if viewpoint is None:
        outward = p - c.mean(axis=0)
    else:
        view = np.asarray(viewpoint, dtype=float)
        if view.shape != (3,) or not np.all(np.isfinite(view)):
            raise ValueError(f"viewpoint must be 3 finite numbers (m), got {viewpoint!r}")
        outward = view - p
    flip = np.einsum("ij,ij->i", n, outward) < 0
    n[flip] = -n[flip]
    return n


def _target_normals(
    p: np.ndarray, c: np.ndarray, normals: np.ndarray | None, viewpoint: np.ndarray | None
) -> np.ndarray:
    if normals is None:
        return estimate_normals(p, c, viewpoint=viewpoint)
    nrm = np.asarray(normals, dtype=float)
    if nrm.shape != c.shape:
        raise ValueError(f"normals must have the cloud's shape {c.shape}, got {nrm.shape}")
    if not np.all(np.isfinite(nrm)):
        raise ValueError("normals contain NaN or infinite values")
    _, nearest = cKDTree(c).query(p, k=1)
    return _unit_rows(nrm[nearest], "normals")


def _facet_planes(p: np.ndarray, n: np.ndarray, cloud: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per target: offset of its facet plane along n (m) and the robust spread of its
    nearest cloud points about that plane (m)."""
    k = min(FACET_NEIGHBOURS, cloud.shape[0])
    _, idx = cKDTree(cloud).query(p, k=k)
    idx = idx.reshape(p.shape[0], k)
    offsets = np.einsum("mki,mi->mk", cloud[idx] - p[:, None, :], n)
    shift = np.median(offsets, axis=1)
    spread = 1.4826 * np.median(np.abs(offsets - shift[:, None]), axis=1)
    return shift, spread


def _noise_floor(
    cloud: np.ndarray, normals: np.ndarray | None, viewpoint: np.ndarray | None
) -> float:
    """The cloud's typical facet spread (m): the median over a sample of its points, so a
    target whose few neighbours happen to lie flat still gets the surface's noise."""
    sample = cloud[:: max(1, cloud.shape[0] // NOISE_SAMPLE)]
    _, spread = _facet_planes(sample, _target_normals(sample, cloud, normals, viewpoint), cloud)
    return float(np.median(spread))


def _corridor_blocked(
    p: np.ndarray,
    n: np.ndarray,
    shift: np.ndarray,
    tolerance: np.ndarray,
    cloud: np.ndarray,
    direction: np.ndarray,
    length: float,
    half_width: float,
) -> np.ndarray:
    """Whether each target's corridor holds a cloud point in front of its facet.

    The box [p - length * d, p] x [-half_width, half_width]^2 is made a cube by scaling the
    axis of d, so one Chebyshev-ball query per target finds exactly the points inside it.
    """
    if p.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    axis = int(np.argmax(np.abs(direction)))
    half_len = 0.5 * length
    scale = np.ones(3)
    scale[axis] = half_width / half_len
    centre = p - half_len * direction
    tree = cKDTree(cloud * scale)
    hits = tree.query_ball_point(centre * scale, r=half_width, p=np.inf, return_sorted=False)
    counts = np.fromiter((len(h) for h in hits), dtype=np.int64, count=len(hits))
    flat = np.fromiter(chain.from_iterable(hits), dtype=np.int64, count=int(counts.sum()))
    owner = np.repeat(np.arange(p.shape[0]), counts)
    height = np.einsum("ij,ij->i", n[owner], cloud[flat] - p[owner]) - shift[owner]
    blocked = np.zeros(p.shape[0], dtype=bool)
    blocked[owner[height > tolerance[owner]]] = True
    return blocked


def _evaluate(
    points: np.ndarray,
    cloud: np.ndarray,
    normals: np.ndarray | None,
    ball_radius: float,
    margin: float,
    max_angle_deg: float,
    table_z: float,
    table_clearance: float,
    corridor_length: float,
    facet_tolerance: float,
    noise_sigmas: float,
    viewpoint: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray]:
    """Validity matrix (m, 5) and the targets' outward normals (m, 3)."""
    p = _as_points(points, "points")
    c = _as_points(cloud, "cloud")
    if c.shape[0] == 0:
        raise ValueError("cloud is empty")
    for name, value in (
        ("ball_radius", ball_radius),
        ("corridor_length", corridor_length),
    ):
        if not np.isfinite(value) or value <= 0:
            raise ValueError(f"{name} must be a positive length (m), got {value}")
    for name, value in (
        ("margin", margin),
        ("table_clearance", table_clearance),
        ("facet_tolerance", facet_tolerance),
        ("noise_sigmas", noise_sigmas),
    ):
        if not np.isfinite(value) or value < 0:
            raise ValueError(f"{name} must be a non-negative length (m), got {value}")
    if not 0.0 < max_angle_deg < 90.0:
        raise ValueError(f"max_angle_deg must be in (0, 90), got {max_angle_deg}")
    valid = np.zeros((p.shape[0], len(DIRECTION_NAMES)), dtype=bool)
    if p.shape[0] == 0:
        return valid, np.zeros((0, 3))
    n = _target_normals(p, c, normals, viewpoint)
    shift, spread = _facet_planes(p, n, c)
    noise = np.maximum(spread, _noise_floor(c, normals, viewpoint))
    tolerance = np.maximum(facet_tolerance, noise_sigmas * noise)
    half_width = ball_radius + margin
    cos_limit = np.cos(np.deg2rad(max_angle_deg))
    above_table = p[:, 2] >= table_z + ball_radius + table_clearance
    top_length = float(c[:, 2].max() - p[:, 2].min()) + half_width
    for j, name in enumerate(DIRECTION_NAMES):
        d = DIRECTION_VECTORS[name]
        ok = n @ -d >= cos_limit
        if j != _Z_MINUS:
            ok &= above_table
        length = max(top_length, corridor_length) if j == _Z_MINUS else corridor_length
        idx = np.flatnonzero(ok)
        blocked = _corridor_blocked(
            p[idx], n[idx], shift[idx], tolerance[idx], c, d, length, half_width
        )
        valid[idx[~blocked], j] = True
    return valid, n


def valid_directions(
    points: np.ndarray,
    cloud: np.ndarray,
    normals: np.ndarray | None = None,
    *,
    ball_radius: float = BALL_RADIUS,
    margin: float = 0.001,
    max_angle_deg: float = 45.0,
    table_z: float = 0.0,
    table_clearance: float = 0.002,
    corridor_length: float = 0.03,
    facet_tolerance: float = 0.0015,
    noise_sigmas: float = 4.0,
    viewpoint: np.ndarray | None = None,
) -> np.ndarray:
    """Which directions can probe each point (rules in the module docstring).

    Args:
        points: targets p*, shape (m, 3) (m).
        cloud: the object cloud, shape (n, 3) (m).
        normals: outward unit normals of the cloud points, shape (n, 3); a target takes
            the normal of its nearest cloud point. Estimated by :func:`estimate_normals`
            when None.
        ball_radius, margin: the corridor's half-width is their sum (m).
        max_angle_deg: largest angle between the outward normal and -d.
        table_z, table_clearance: the table's height and the ball's clearance above it (m).
        corridor_length: length of the lateral corridors (m).
        facet_tolerance: least height (m) above the target's facet plane at which a
            cloud point blocks.
        noise_sigmas: the blocking height is at least this many robust standard
            deviations of the facet's neighbours about the plane (a noisy surface).
        viewpoint: camera position for normal estimation, see :func:`estimate_normals`.

    Returns:
        (m, 5) bool, columns in ``DIRECTION_NAMES`` order.
    """
    return _evaluate(
        points,
        cloud,
        normals,
        ball_radius,
        margin,
        max_angle_deg,
        table_z,
        table_clearance,
        corridor_length,
        facet_tolerance,
        noise_sigmas,
        viewpoint,
    )[0]


def choose_directions(
    points: np.ndarray,
    cloud: np.ndarray,
    normals: np.ndarray | None = None,
    *,
    ball_radius: float = BALL_RADIUS,
    margin: float = 0.001,
    max_angle_deg: float = 45.0,
    table_z: float = 0.0,
    table_clearance: float = 0.002,
    corridor_length: float = 0.03,
    facet_tolerance: float = 0.0015,
    noise_sigmas: float = 4.0,
    viewpoint: np.ndarray | None = None,
) -> list[str | None]:
    """One probe direction per target: ``z-`` when valid, else the lateral direction that
    best faces the target's facet, else None (unprobeable).

    Arguments as :func:`valid_directions`.
    """
    valid, n = _evaluate(
        points,
        cloud,
        normals,
        ball_radius,
        margin,
        max_angle_deg,
        table_z,
        table_clearance,
        corridor_length,
        facet_tolerance,
        noise_sigmas,
        viewpoint,
    )
    if valid.shape[0] == 0:
        return []
    facing = n @ -np.stack([DIRECTION_VECTORS[d] for d in DIRECTION_NAMES]).T
    score = np.where(valid, facing, -np.inf)
    score[valid[:, _Z_MINUS], _Z_MINUS] = np.inf
    best = np.argmax(score, axis=1)
    return [DIRECTION_NAMES[b] if valid[i, b] else None for i, b in enumerate(best)]
