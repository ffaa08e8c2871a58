"""The object's outline on the table plane and the GP1 exploration space E1 (paper Sec. II-B.3).

The outline is an alpha shape of the cloud projected on the table plane (x, y of the world
frame W, m): the Delaunay triangles of the projected points whose circumradius is below
``alpha`` are kept, and the edges that belong to exactly one kept triangle are chained into
rings. Unlike a bounding box or convex hull it follows concave outlines, leaves holes where
the cloud has them (a tube lying in an O or U shape) and splits separate parts into separate
rings. Kept triangles are oriented counter-clockwise, so each boundary edge has the kept
region on its left: outer rings come out CCW and holes CW, which is what the winding-number
test of :mod:`hardprobe.perception.winding` needs.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence

import numpy as np
from scipy.spatial import Delaunay, QhullError, cKDTree

from hardprobe.perception.winding import points_in_outline

#: Default alpha as a multiple of the cloud's sampling scale (see :func:`sampling_scale`).
ALPHA_PER_SCALE = 2.0

#: The neighbour whose distance measures the sampling scale.
SCALE_NEIGHBOUR = 6


def _as_cloud(cloud: np.ndarray, name: str = "cloud") -> np.ndarray:
    c = np.asarray(cloud, dtype=float)
    if c.ndim != 2 or c.shape[1] not in (2, 3):
        raise ValueError(f"{name} must have shape (n, 3) or (n, 2), got {c.shape}")
    if not np.all(np.isfinite(c)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return c


def median_spacing(cloud: np.ndarray, k: int = 1) -> float:
    """Median distance from each point to its k-th nearest distinct neighbour (m).

    Measured in the cloud's own dimension (3D for an (n, 3) cloud), so a side wall that
    projects onto a line does not make the spacing look smaller than the sampling.
    """
    c = np.unique(_as_cloud(cloud), axis=0)
    if k < 1:
        raise ValueError(f"k must be at least 1, got {k}")
    if c.shape[0] < k + 1:
        raise ValueError(f"need at least {k + 1} distinct points to measure the spacing")
    d, _ = cKDTree(c).query(c, k=k + 1)
    return float(np.median(d[:, k]))


def sampling_scale(cloud: np.ndarray) -> float:
    """Median distance to the 6th nearest neighbour (m): about 1.4 spacings on a square
    grid and 1.4 / sqrt(density) for random samples, so it stays robust where the nearest
    neighbour of random samples is much closer than the gaps between them."""
    c = np.unique(_as_cloud(cloud), axis=0)
    return median_spacing(c, k=min(SCALE_NEIGHBOUR, c.shape[0] - 1))


def _circumradii(xy: np.ndarray, simplices: np.ndarray) -> np.ndarray:
    a, b, c = (xy[simplices[:, i]] for i in range(3))
    la = np.linalg.norm(b - c, axis=1)
    lb = np.linalg.norm(c - a, axis=1)
    lc = np.linalg.norm(a - b, axis=1)
    cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    area2 = np.abs(cross)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(area2 > 0, la * lb * lc / (2.0 * area2), np.inf)


def _boundary_edges(xy: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Directed edges (i, j) used by exactly one CCW triangle: the region lies on their left."""
    a, b, c = (xy[triangles[:, i]] for i in range(3))
    cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    tri = triangles.copy()
    cw = cross < 0
    tri[cw] = tri[cw][:, [0, 2, 1]]
    edges = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    undirected = np.sort(edges, axis=1)
    _, inverse, counts = np.unique(undirected, axis=0, return_inverse=True, return_counts=True)
    return edges[counts[inverse.reshape(-1)] == 1]


def _first_clockwise(xy: np.ndarray, prev: int, cur: int, candidates: list[int]) -> int:
    """Index into ``candidates`` of the edge from ``cur`` met first turning clockwise from
    the direction back to ``prev``."""
    back = xy[prev] - xy[cur]
    out = xy[candidates] - xy[cur]
    turn = np.arctan2(back[1], back[0]) - np.arctan2(out[:, 1], out[:, 0])
    return int(np.argmin(np.mod(turn, 2.0 * np.pi)))


def _chain_rings(xy: np.ndarray, edges: np.ndarray) -> list[np.ndarray]:
    """Chain directed boundary edges into closed rings of vertex indices.

    Where the region touches itself at a vertex (two outgoing edges), the walk takes the
    first outgoing edge clockwise from the way it came in, which keeps each ring on the
    boundary of one piece of the region.
    """
    outgoing: dict[int, list[int]] = defaultdict(list)
    for i, j in edges:
        outgoing[int(i)].append(int(j))
    rings: list[np.ndarray] = []
    for start in sorted(outgoing):
        while outgoing[start]:
            ring = [start]
            prev, cur = start, outgoing[start].pop()
            while cur != start:
                ring.append(cur)
                nxt = outgoing[cur]
                if not nxt:
                    raise RuntimeError("alpha-shape boundary does not close; please report")
                k = 0 if len(nxt) == 1 else _first_clockwise(xy, prev, cur, nxt)
                prev, cur = cur, nxt.pop(k)
            rings.append(np.asarray(ring))
    return rings


def signed_area(ring_xy: np.ndarray) -> float:
    """Shoelace area of a ring (m^2): positive when counter-clockwise, negative for holes."""
    ring_xy = np.asarray(ring_xy, dtype=float)
    x, y = ring_xy[:, 0], ring_xy[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def object_outline(
    cloud: np.ndarray,
    alpha: float | None = None,
    *,
    min_area: float | None = None,
) -> list[np.ndarray]:
    """Concave outline of a cloud projected on the table plane, as rings.

    Args:
        cloud: points, shape (n, 3) (projected to x, y) or (n, 2), m.
        alpha: circumradius limit of the kept Delaunay triangles (m). Default:
            ``ALPHA_PER_SCALE`` times :func:`sampling_scale` (about 2.8 grid spacings), so
            gaps narrower than about 5 spacings are bridged and wider ones stay open.
        min_area: rings enclosing less than this area (m^2) are dropped as sampling
            artefacts (isolated triangles, pinholes). Default ``alpha**2``.

    Returns:
        Rings of (x, y) vertices, each (k, 2) and not repeating its first vertex; outer
        rings counter-clockwise, holes clockwise. Largest ring first.
    """
    c = _as_cloud(cloud)
    xy = np.unique(c[:, :2], axis=0)
    if xy.shape[0] < 3:
        raise ValueError(
            f"need at least 3 distinct (x, y) points for an outline, got {xy.shape[0]}"
        )
    if alpha is None:
        alpha = ALPHA_PER_SCALE * sampling_scale(c)
    if not np.isfinite(alpha) or alpha <= 0:
        raise ValueError(f"alpha must be a positive length (m), got {alpha}")
    if min_area is None:
        min_area = alpha**2
    try:
        tri = Delaunay(xy)
    except QhullError as err:
        raise ValueError("the projected points are collinear; no outline can enclose them") from err
    keep = _circumradii(xy, tri.simplices) < alpha
    if not keep.any():
        raise ValueError(
            f"no Delaunay triangle has a circumradius below alpha = {alpha:.4g} m; "
            "the cloud is too sparse for this alpha"
        )
    rings = []
    for ring_idx in _chain_rings(xy, _boundary_edges(xy, tri.simplices[keep])):
        ring = xy[ring_idx]
        if ring.shape[0] >= 3 and abs(signed_area(ring)) >= min_area:
            rings.append(ring)
    if not rings:
        raise ValueError(f"every outline ring encloses less than min_area = {min_area:.3g} m^2")
    rings.sort(key=lambda r: -abs(signed_area(r)))
    return rings


def distance_to_outline(points_xy: np.ndarray, outline: Sequence[np.ndarray]) -> np.ndarray:
    """Distance (m) from each (x, y) point, shape (m, 2), to the nearest edge of any ring.

    Unsigned: combine with :func:`points_in_outline` for the side. Loops over edges with
    arrays over points, so memory stays O(m).
    """
    points_xy = np.asarray(points_xy, dtype=float)
    if points_xy.ndim != 2 or points_xy.shape[1] != 2:
        raise ValueError(f"points_xy must have shape (m, 2), got {points_xy.shape}")
    best = np.full(points_xy.shape[0], np.inf)
    for ring in outline:
        r = np.asarray(ring, dtype=float)
        for a, b in zip(r, np.roll(r, -1, axis=0), strict=True):
            ab = b - a
            len2 = float(ab @ ab)
            ap = points_xy - a
            t = np.clip(ap @ ab / len2, 0.0, 1.0) if len2 > 0 else np.zeros(len(ap))
            d = np.linalg.norm(ap - t[:, None] * ab, axis=1)
            np.minimum(best, d, out=best)
    return best


def exploration_space(
    cloud: np.ndarray,
    spacing: float = 0.005,
    outline: Sequence[np.ndarray] | None = None,
    *,
    inset: float = 0.0,
    alpha: float | None = None,
) -> np.ndarray:
    """The GP1 candidate set E1: grid points (x, y) inside the object's outline.

    The grid is aligned to multiples of ``spacing`` in W (so the same object gives the same
    grid wherever its cloud starts) and covers the outline's bounding box; points with a
    nonzero total winding number are kept.

    Args:
        cloud: the raw object cloud T0, shape (n, 3) or (n, 2) (m).
        spacing: grid step (m).
        outline: rings from :func:`object_outline`; computed from ``cloud`` when None.
        inset: drop candidates closer than this to the outline (m), e.g. the ball radius
            so a ``z-`` probe does not land on the object's edge.
        alpha: passed to :func:`object_outline` when the outline is computed here.

    Returns:
        (m, 2) candidate points, sorted by y then x.
    """
    if not np.isfinite(spacing) or spacing <= 0:
        raise ValueError(f"spacing must be a positive length (m), got {spacing}")
    if not np.isfinite(inset) or inset < 0:
        raise ValueError(f"inset must be a non-negative length (m), got {inset}")
    rings = object_outline(cloud, alpha) if outline is None else [np.asarray(r) for r in outline]
    if not rings:
        raise ValueError("outline has no rings")
    allv = np.concatenate(rings)
    lo = np.ceil(allv.min(axis=0) / spacing).astype(np.int64)
    hi = np.floor(allv.max(axis=0) / spacing).astype(np.int64)
    gx = np.arange(lo[0], hi[0] + 1) * spacing
    gy = np.arange(lo[1], hi[1] + 1) * spacing
    X, Y = np.meshgrid(gx, gy)
    grid = np.column_stack([X.ravel(), Y.ravel()])
    if grid.shape[0] == 0:
        raise ValueError(f"the outline is smaller than one grid step of {spacing} m")
    inside = points_in_outline(grid, rings)
    candidates = grid[inside]
    if inset > 0 and candidates.shape[0]:
        candidates = candidates[distance_to_outline(candidates, rings) >= inset]
    if candidates.shape[0] == 0:
        raise ValueError(
            f"no grid point at spacing {spacing} m lies inside the outline"
            + (f" farther than inset {inset} m from its edge" if inset > 0 else "")
        )
    return candidates
