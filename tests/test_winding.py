"""Winding-number point-in-polygon test against matplotlib, plus property tests."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from matplotlib.path import Path

from hardprobe.perception import distance_to_outline, points_in_outline, winding_number


def _star(n_tips: int, r_out: float, r_in: float) -> np.ndarray:
    ang = np.pi / 2 + np.arange(2 * n_tips) * np.pi / n_tips
    r = np.where(np.arange(2 * n_tips) % 2 == 0, r_out, r_in)
    return np.column_stack([r * np.cos(ang), r * np.sin(ang)])


CONVEX = np.array([[0.0, 0.0], [4.0, -1.0], [6.0, 2.0], [3.0, 5.0], [-1.0, 3.0]])
STAR = _star(7, 3.0, 1.1)
U_SHAPE = np.array([[0, 0], [5, 0], [5, 4], [4, 4], [4, 1], [1, 1], [1, 4], [0, 4]], dtype=float)
# Two CCW squares traced as one ring that passes through (1, 1) twice.
TOUCHING_LOBES = np.array(
    [[0, 0], [1, 0], [1, 1], [2, 1], [2, 2], [1, 2], [1, 1], [0, 1]], dtype=float
)
# A square with a square hole joined to the outside by a zero-width slit (edges that touch).
KEYHOLE = np.array(
    [
        [0, 0],
        [4, 0],
        [4, 4],
        [0, 4],
        [0, 2],
        [1, 2],
        [1, 3],
        [3, 3],
        [3, 1],
        [1, 1],
        [1, 2],
        [0, 2],
    ],
    dtype=float,
)


def _random_points(ring: np.ndarray, n: int = 10_000, seed: int = 0) -> np.ndarray:
    lo, hi = ring.min(axis=0) - 0.5, ring.max(axis=0) + 0.5
    return np.random.default_rng(seed).uniform(lo, hi, size=(n, 2))


@pytest.mark.parametrize(
    "ring",
    [CONVEX, CONVEX[::-1], STAR, U_SHAPE, U_SHAPE[::-1], TOUCHING_LOBES, KEYHOLE],
    ids=["convex", "convex_cw", "star", "u", "u_cw", "touching_lobes", "keyhole"],
)
def test_agrees_with_matplotlib(ring: np.ndarray) -> None:
    pts = _random_points(ring)
    away = distance_to_outline(pts, [ring]) > 1e-9
    assert away.sum() > 9_990
    mine = winding_number(pts, ring) != 0
    ref = Path(ring).contains_points(pts)
    np.testing.assert_array_equal(mine[away], ref[away])
    assert 0.05 < mine.mean() < 0.95


def test_orientation_sets_the_sign() -> None:
    pts = _random_points(U_SHAPE)
    w = winding_number(pts, U_SHAPE)
    assert set(np.unique(w)) == {0, 1}
    np.testing.assert_array_equal(winding_number(pts, U_SHAPE[::-1]), -w)


def test_pentagram_centre_winds_twice() -> None:
    tips = _star(5, 2.0, 2.0)[::2]
    pentagram = tips[[0, 2, 4, 1, 3]]
    pts = _random_points(pentagram)
    w = winding_number(pts, pentagram)
    assert winding_number(np.zeros((1, 2)), pentagram)[0] == 2
    away = distance_to_outline(pts, [pentagram]) > 1e-9
    even_odd = Path(pentagram).contains_points(pts)
    np.testing.assert_array_equal((w % 2 == 1)[away], even_odd[away])
    assert points_in_outline(np.zeros((1, 2)), [pentagram])[0]


def test_hole_ring_cancels_outer_ring() -> None:
    outer = np.array([[0, 0], [4, 0], [4, 4], [0, 4]], dtype=float)
    hole = np.array([[1, 1], [1, 3], [3, 3], [3, 1]], dtype=float)
    pts = np.array([[0.5, 0.5], [2.0, 2.0], [5.0, 5.0], [3.5, 2.0]])
    np.testing.assert_array_equal(points_in_outline(pts, [outer, hole]), [True, False, False, True])
    np.testing.assert_array_equal(points_in_outline(pts, outer), [True, True, False, True])


def test_closing_vertex_repeated_is_harmless() -> None:
    pts = _random_points(STAR, 2_000)
    closed = np.vstack([STAR, STAR[:1]])
    np.testing.assert_array_equal(winding_number(pts, closed), winding_number(pts, STAR))


@pytest.mark.parametrize(
    ("points", "ring", "match"),
    [
        (np.zeros((3, 3)), CONVEX, "points_xy"),
        (np.array([[np.nan, 0.0]]), CONVEX, "NaN"),
        (np.zeros((1, 2)), CONVEX[:2], "at least 3"),
        (np.zeros((1, 2)), np.array([[0, 0], [1, np.inf], [1, 1]]), "NaN or infinite"),
        (np.zeros((1, 2)), np.zeros((4, 3)), "ring must have shape"),
    ],
)
def test_bad_input(points: np.ndarray, ring: np.ndarray, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        winding_number(points, ring)


def test_empty_outline_rejected() -> None:
    with pytest.raises(ValueError, match="no rings"):
        points_in_outline(np.zeros((1, 2)), [])


coord = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)
vertex = st.tuples(coord, coord)
polygon = st.lists(vertex, min_size=3, max_size=12).map(lambda v: np.asarray(v, dtype=float))
queries = st.lists(vertex, min_size=1, max_size=20).map(lambda v: np.asarray(v, dtype=float))


def _away_from_edges(pts: np.ndarray, ring: np.ndarray) -> np.ndarray:
    return pts[distance_to_outline(pts, [ring]) > 1e-9]


@settings(max_examples=200, deadline=None)
@given(polygon, queries)
def test_reversal_flips_sign(ring: np.ndarray, pts: np.ndarray) -> None:
    pts = _away_from_edges(pts, ring)
    assume(pts.shape[0] > 0)
    np.testing.assert_array_equal(winding_number(pts, ring[::-1]), -winding_number(pts, ring))


@settings(max_examples=200, deadline=None)
@given(polygon, queries, st.integers(0, 11), st.integers(1, 3))
def test_duplicated_vertices_do_not_matter(
    ring: np.ndarray, pts: np.ndarray, at: int, copies: int
) -> None:
    pts = _away_from_edges(pts, ring)
    assume(pts.shape[0] > 0)
    i = at % ring.shape[0]
    doubled = np.insert(ring, i, np.repeat(ring[i : i + 1], copies, axis=0), axis=0)
    np.testing.assert_array_equal(winding_number(pts, doubled), winding_number(pts, ring))


@settings(max_examples=200, deadline=None)
@given(polygon, queries, st.integers(0, 11), st.floats(0.1, 0.9))
def test_collinear_vertex_does_not_matter(
    ring: np.ndarray, pts: np.ndarray, at: int, t: float
) -> None:
    i = at % ring.shape[0]
    a, b = ring[i], ring[(i + 1) % ring.shape[0]]
    split = np.insert(ring, i + 1, a + t * (b - a), axis=0)
    pts = _away_from_edges(_away_from_edges(pts, ring), split)
    assume(pts.shape[0] > 0)
    np.testing.assert_array_equal(winding_number(pts, split), winding_number(pts, ring))


@settings(max_examples=100, deadline=None)
@given(polygon, queries, st.integers(0, 11))
def test_start_vertex_does_not_matter(ring: np.ndarray, pts: np.ndarray, shift: int) -> None:
    pts = _away_from_edges(pts, ring)
    assume(pts.shape[0] > 0)
    np.testing.assert_array_equal(
        winding_number(pts, np.roll(ring, shift, axis=0)), winding_number(pts, ring)
    )
