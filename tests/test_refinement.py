"""The refined cloud: probes replace the coordinate along their direction."""

from __future__ import annotations

import numpy as np
import pytest

from hardprobe.frames import DIRECTION_NAMES
from hardprobe.perception import RefinedCloud

RAW = np.array([[0.0, 0.0, 0.05], [0.06, 0.01, 0.03], [-0.06, -0.02, 0.02], [0.01, 0.04, 0.025]])


def test_apply_probe_replaces_only_the_probe_axis() -> None:
    cloud = RefinedCloud(RAW)
    contact = np.array([0.0011, -0.0012, 0.0487])
    new = cloud.apply_probe(0, "z-", contact)
    np.testing.assert_array_equal(new, [0.0, 0.0, 0.0487])
    np.testing.assert_array_equal(cloud.points[0], new)
    np.testing.assert_array_equal(cloud.points[1:], RAW[1:])
    cloud.apply_probe(1, "x-", [0.0585, 0.02, 0.031])
    cloud.apply_probe(2, "x+", [-0.0592, 0.0, 0.0])
    cloud.apply_probe(3, "y-", [0.5, 0.0415, 0.5])
    expected = RAW.copy()
    expected[0, 2], expected[1, 0], expected[2, 0], expected[3, 1] = 0.0487, 0.0585, -0.0592, 0.0415
    np.testing.assert_array_equal(cloud.points, expected)
    np.testing.assert_array_equal(cloud.measured, [True, True, True, True])
    np.testing.assert_array_equal(cloud.raw, RAW)


@pytest.mark.parametrize("direction", DIRECTION_NAMES)
def test_each_direction_uses_its_axis(direction: str) -> None:
    cloud = RefinedCloud(RAW)
    cloud.apply_probe(1, direction, [1.0, 2.0, 3.0])
    axis = {"x": 0, "y": 1, "z": 2}[direction[0]]
    changed = np.flatnonzero(cloud.points[1] != RAW[1])
    np.testing.assert_array_equal(changed, [axis])
    assert cloud.points[1, axis] == [1.0, 2.0, 3.0][axis]
    np.testing.assert_array_equal(cloud.measured, [False, True, False, False])


def test_penetration_moves_back_against_the_direction() -> None:
    cloud = RefinedCloud(RAW)
    # z- pressed 1.06 mm into a soft top before the threshold: the surface is that far up.
    cloud.apply_probe(0, "z-", [0.0, 0.0, 0.048], penetration=0.00106)
    assert cloud.points[0, 2] == pytest.approx(0.04906)
    cloud.apply_probe(2, "x+", [-0.058, 0.0, 0.0], penetration=0.0004)
    assert cloud.points[2, 0] == pytest.approx(-0.0584)


def test_later_probe_overwrites_and_raw_is_kept() -> None:
    cloud = RefinedCloud(RAW)
    cloud.apply_probe(0, "z-", [0.0, 0.0, 0.049])
    cloud.apply_probe(0, "z-", [0.0, 0.0, 0.0485])
    assert cloud.points[0, 2] == 0.0485
    assert cloud.raw[0, 2] == 0.05
    assert cloud.measured.sum() == 1 and len(cloud) == 4


def test_views_are_read_only_and_input_is_copied() -> None:
    raw = RAW.copy()
    cloud = RefinedCloud(raw)
    raw[0, 0] = 9.0
    assert cloud.raw[0, 0] == 0.0
    for arr in (cloud.points, cloud.measured, cloud.raw):
        with pytest.raises(ValueError, match="read-only"):
            arr[0] = 1


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((4, "z-", [0, 0, 0]), "outside the cloud"),
        ((-1, "z-", [0, 0, 0]), "outside the cloud"),
        ((1.0, "z-", [0, 0, 0]), "integer"),
        ((0, "z+", [0, 0, 0]), "unknown probe direction"),
        ((0, "z-", [0, 0]), "3 finite numbers"),
        ((0, "z-", [0, np.nan, 0]), "3 finite numbers"),
    ],
)
def test_bad_probe(args: tuple, match: str) -> None:
    cloud = RefinedCloud(RAW)
    with pytest.raises(ValueError, match=match):
        cloud.apply_probe(*args)
    assert not cloud.measured.any()


def test_bad_raw_points_and_penetration() -> None:
    with pytest.raises(ValueError, match="shape"):
        RefinedCloud(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="NaN"):
        RefinedCloud(np.array([[0.0, np.inf, 0.0]]))
    with pytest.raises(ValueError, match="penetration"):
        RefinedCloud(RAW).apply_probe(0, "z-", [0, 0, 0], penetration=-0.001)
