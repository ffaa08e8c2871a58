"""Winding-number point-in-polygon test (Hormann and Agathos, 2001), vectorised over points.

The paper (Sec. II-B.3) keeps a GP1 candidate (x, y) only when it lies inside the object's
outline on the table plane; the outline may be non-convex, have holes and touch itself, so
the test is the winding number rather than ray-crossing parity. Coordinates are in the table
plane of the world frame W (m), but nothing here depends on units.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def _as_points_xy(points_xy: np.ndarray) -> np.ndarray:
    p = np.asarray(points_xy, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"points_xy must have shape (m, 2), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("points_xy contains NaN or infinite values")
    return p


def _as_ring(ring: np.ndarray) -> np.ndarray:
    r = np.asarray(ring, dtype=float)
    if r.ndim != 2 or r.shape[1] != 2:
        raise ValueError(f"a ring must have shape (k, 2), got {r.shape}")
    if r.shape[0] < 3:
        raise ValueError(f"a ring needs at least 3 vertices, got {r.shape[0]}")
    if not np.all(np.isfinite(r)):
        raise ValueError("a ring contains NaN or infinite vertices")
    return r


def winding_number(points_xy: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """Winding number of the closed polygon ``ring`` around each query point.

    Implements the winding-number algorithm of Hormann and Agathos (2001, "The point in
    polygon problem for arbitrary polygons", Comput. Geom. 20): for every edge that crosses the
    horizontal line through the query point (half-open in y), add +1 for an upward edge
    with the point on its left and -1 for a downward edge with the point on its right.
    The paper's x-quadrant early outs are replaced by the orientation determinant for
    every crossing edge, which gives the same count and vectorises in NumPy (loop over
    edges, arrays over points).

    Args:
        points_xy: query points, shape (m, 2).
        ring: polygon vertices in order, shape (k, 2), k >= 3; closed implicitly (a
            repeated closing vertex is harmless). Counter-clockwise rings give +1 inside.

    Returns:
        (m,) int array. Points exactly on an edge get the value of the half-open rule,
        which is either neighbour's; callers needing the boundary must test it apart.
    """
    p = _as_points_xy(points_xy)
    r = _as_ring(ring)
    x, y = p[:, 0], p[:, 1]
    w = np.zeros(p.shape[0], dtype=np.int64)
    for (xi, yi), (xj, yj) in zip(r, np.roll(r, -1, axis=0), strict=True):
        below_i = yi <= y
        below_j = yj <= y
        upward = below_i & ~below_j
        downward = ~below_i & below_j
        if not (upward.any() or downward.any()):
            continue
        det = (xi - x) * (yj - y) - (xj - x) * (yi - y)
        w += (upward & (det > 0)).astype(np.int64)
        w -= (downward & (det < 0)).astype(np.int64)
    return w


def _as_rings(outline: Sequence[np.ndarray] | np.ndarray) -> list[np.ndarray]:
    if isinstance(outline, np.ndarray) and outline.ndim == 2:
        return [outline]
    rings = list(outline)
    if not rings:
        raise ValueError("outline has no rings")
    return rings


def points_in_outline(
    points_xy: np.ndarray, outline: Sequence[np.ndarray] | np.ndarray
) -> np.ndarray:
    """Whether each point lies inside an outline made of several rings.

    The outline is the list returned by :func:`object_outline` (outer rings CCW, holes
    CW); a point is inside when the total winding number over all rings is nonzero, so a
    hole's CW ring cancels its enclosing CCW ring. A single (k, 2) array is taken as a
    one-ring outline.

    Returns:
        (m,) bool array.
    """
    p = _as_points_xy(points_xy)
    total = np.zeros(p.shape[0], dtype=np.int64)
    for ring in _as_rings(outline):
        total += winding_number(p, ring)
    return total != 0
