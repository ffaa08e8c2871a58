"""GP1's training set: the raw cloud's top surface."""

import numpy as np
import pytest

from hardprobe.planning.surface import top_surface_mask
from hardprobe.planning.synthetic import SyntheticSteak


def test_noisy_steak_top_is_kept_and_side_walls_dropped():
    steak = SyntheticSteak()
    cloud = steak.sample(1000, noise=0.002, side_fraction=0.3, seed=2)
    is_top = np.arange(1000) < 700
    mask = top_surface_mask(cloud)
    assert np.count_nonzero(mask & is_top) >= 0.9 * 700
    assert np.count_nonzero(mask & ~is_top) <= 0.1 * 300
    kept_sides = cloud[mask & ~is_top]
    assert np.all(kept_sides[:, 2] > steak.top_z(kept_sides[:, :2]) - 0.012)


def _plane(rng, x, y, z, n):
    return np.column_stack([rng.uniform(*x, n), rng.uniform(*y, n), np.full(n, z)])


def test_points_under_an_overhang_are_not_top_surface():
    rng = np.random.default_rng(0)
    floor = _plane(rng, (-0.05, 0.05), (-0.03, 0.03), 0.01, 1500)
    roof = _plane(rng, (0.0, 0.05), (-0.03, 0.03), 0.04, 800)
    underside = _plane(rng, (0.0, 0.05), (-0.03, 0.03), 0.02, 800)
    cloud = np.concatenate([floor, roof, underside])
    normals = np.tile([0.0, 0.0, 1.0], (cloud.shape[0], 1))
    normals[-800:] = [0.0, 0.0, -1.0]
    for given in (normals, None):
        mask = top_surface_mask(cloud, given)
        floor_mask, roof_mask, under_mask = np.split(mask, [1500, 2300])
        assert roof_mask.all()
        assert not under_mask.any()
        assert not floor_mask[floor[:, 0] > 0.0].any()
        assert floor_mask[floor[:, 0] < -0.012].all()


def test_bad_shapes_raise():
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        top_surface_mask(np.zeros((5, 2)))
    with pytest.raises(ValueError, match="normals"):
        top_surface_mask(np.zeros((5, 3)), np.zeros((4, 3)))
