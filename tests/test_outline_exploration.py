"""Object outline (alpha shape) and the GP1 exploration space E1."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from hardprobe.perception import (
    distance_to_outline,
    exploration_space,
    median_spacing,
    object_outline,
    points_in_outline,
    sampling_scale,
    signed_area,
)

H = 0.002  # sample spacing (m), what the segmented 2 mm voxel cloud gives


def _sample(inside: Callable[[np.ndarray], np.ndarray], lo, hi, seed: int = 0) -> np.ndarray:
    """Jittered 2 mm grid samples of a planar region."""
    rng = np.random.default_rng(seed)
    g = np.mgrid[lo[0] : hi[0] + 1e-9 : H, lo[1] : hi[1] + 1e-9 : H].reshape(2, -1).T
    g = g + rng.normal(0.0, 0.3 * H, g.shape)
    return g[inside(g)]


def _rect(p: np.ndarray, x0: float, x1: float, y0: float, y1: float) -> np.ndarray:
    return (p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1)


def u_region(p: np.ndarray) -> np.ndarray:
    return _rect(p, 0.0, 0.1, 0.0, 0.08) & ~_rect(p, 0.03, 0.07, 0.025, 1.0)


def ring_region(p: np.ndarray) -> np.ndarray:
    r = np.hypot(p[:, 0], p[:, 1])
    return (r >= 0.03) & (r <= 0.06)


def two_blobs(p: np.ndarray) -> np.ndarray:
    return _rect(p, 0.0, 0.04, 0.0, 0.04) | _rect(p, 0.07, 0.1, 0.0, 0.03)


def u_boundary_distance(p: np.ndarray) -> np.ndarray:
    """Distance from each point to the U's boundary, via its exact polygon."""
    u = np.array(
        [[0, 0], [0.1, 0], [0.1, 0.08], [0.07, 0.08], [0.07, 0.025], [0.03, 0.025], [0.03, 0.08],
         [0, 0.08]]
    )  # fmt: skip
    return distance_to_outline(p, [u])


COMPASS = np.array([[np.cos(a), np.sin(a)] for a in np.linspace(0, 2 * np.pi, 16, endpoint=False)])

CASES = {
    "u": (u_region, (0.0, 0.0), (0.1, 0.08), 1, 0),
    "ring": (ring_region, (-0.06, -0.06), (0.06, 0.06), 1, 1),
    "two_blobs": (two_blobs, (0.0, 0.0), (0.1, 0.04), 2, 0),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_outline_follows_the_region(name: str) -> None:
    inside, lo, hi, n_outer, n_holes = CASES[name]
    rings = object_outline(_sample(inside, lo, hi))
    areas = np.array([signed_area(r) for r in rings])
    assert np.count_nonzero(areas > 0) == n_outer
    assert np.count_nonzero(areas < 0) == n_holes
    q = np.random.default_rng(1).uniform(np.subtract(lo, 0.01), np.add(hi, 0.01), (20_000, 2))
    truth = inside(q)
    mine = points_in_outline(q, rings)
    # Away from the true boundary (farther than the default alpha, 3 spacings), they agree.
    far = np.all([inside(q + s) == truth for s in 4 * H * COMPASS], axis=0)
    assert far.sum() > 5_000
    np.testing.assert_array_equal(mine[far], truth[far])


def test_outline_area_close_to_true_area() -> None:
    rings = object_outline(_sample(u_region, (0.0, 0.0), (0.1, 0.08)))
    true_area = 0.1 * 0.08 - 0.04 * 0.055
    area = sum(signed_area(r) for r in rings)
    # The hull runs through the outermost samples, about half a spacing inside the edge.
    perimeter = 2 * (0.1 + 0.08 + 0.055)
    assert true_area - perimeter * H < area <= true_area


def test_outline_of_a_3d_box_surface_is_its_footprint() -> None:
    rng = np.random.default_rng(2)
    top = np.column_stack([rng.uniform(-0.05, 0.05, 2500), rng.uniform(-0.03, 0.03, 2500)])
    top = np.column_stack([top, np.full(2500, 0.04)])
    side = np.column_stack(
        [np.full(1000, 0.05), rng.uniform(-0.03, 0.03, 1000), rng.uniform(0, 0.04, 1000)]
    )
    rings = object_outline(np.vstack([top, side]))
    assert len(rings) == 1
    allv = np.vstack(rings)
    np.testing.assert_allclose(allv.min(axis=0), [-0.05, -0.03], atol=0.003)
    np.testing.assert_allclose(allv.max(axis=0), [0.05, 0.03], atol=0.003)


def test_spacing_is_measured_in_3d() -> None:
    wall = np.array([[0.0, y, z] for y in np.arange(0, 0.02, H) for z in np.arange(0, 0.02, H)])
    assert median_spacing(wall) == pytest.approx(H)
    assert sampling_scale(wall) == pytest.approx(np.sqrt(2) * H)


def test_exploration_space_inside_and_on_grid() -> None:
    cloud = _sample(u_region, (0.0, 0.0), (0.1, 0.08))
    spacing = 0.005
    e1 = exploration_space(cloud, spacing)
    assert (u_region(e1) | (u_boundary_distance(e1) < 1e-9)).all()
    np.testing.assert_allclose(e1 / spacing, np.round(e1 / spacing), atol=1e-9)
    # Nearly every grid node inside the U, except those within a spacing of its edge.
    g = np.mgrid[0:0.1001:spacing, 0:0.0801:spacing].reshape(2, -1).T
    interior = g[u_region(g) & (u_boundary_distance(g) > H)]
    assert e1.shape[0] >= 0.95 * interior.shape[0]
    assert not points_in_outline(np.array([[0.05, 0.06]]), object_outline(cloud))[0]


def test_exploration_space_inset_keeps_off_the_edge() -> None:
    cloud = _sample(ring_region, (-0.06, -0.06), (0.06, 0.06))
    rings = object_outline(cloud)
    e1 = exploration_space(cloud, 0.004, outline=rings, inset=0.005)
    full = exploration_space(cloud, 0.004, outline=rings)
    assert distance_to_outline(e1, rings).min() >= 0.005
    assert 0 < e1.shape[0] < full.shape[0]
    r = np.hypot(e1[:, 0], e1[:, 1])
    assert r.min() > 0.03 + 0.004 and r.max() < 0.06 - 0.004


def test_too_few_or_degenerate_points() -> None:
    with pytest.raises(ValueError, match="at least 3"):
        object_outline(np.array([[0.0, 0.0], [0.01, 0.0], [0.0, 0.0]]))
    with pytest.raises(ValueError, match="collinear"):
        object_outline(np.column_stack([np.linspace(0, 0.1, 20), np.zeros(20)]))
    with pytest.raises(ValueError, match="shape"):
        object_outline(np.zeros((10, 4)))
    with pytest.raises(ValueError, match="NaN"):
        object_outline(np.array([[0.0, 0.0], [1.0, np.nan], [0.0, 1.0]]))
    with pytest.raises(ValueError, match="too sparse"):
        object_outline(np.array([[0.0, 0.0], [0.1, 0.0], [0.0, 0.1]]), alpha=0.01)
    with pytest.raises(ValueError, match="alpha"):
        object_outline(_sample(u_region, (0.0, 0.0), (0.1, 0.08)), alpha=-1.0)


def test_exploration_space_bad_spacing() -> None:
    cloud = _sample(u_region, (0.0, 0.0), (0.1, 0.08))
    with pytest.raises(ValueError, match="spacing"):
        exploration_space(cloud, 0.0)
    with pytest.raises(ValueError, match="no grid point"):
        exploration_space(cloud, 0.005, inset=0.05)
