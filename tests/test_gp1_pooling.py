"""GP1 on the raw top points pooled in x-y cells (``HeightLayer(bin_size=...)``): one row a cell
at its points' mean, with the camera variance over the count. On a synthetic steak whose fitted
length scale is ~40 mm, 3 mm cells keep GP1's posterior at the exploration space within 50 um
and 0.2 % of the unpooled one (measured 30 um, 0.06 %); 30 mm cells, near the length scale, do
not (measured 0.9 mm, 15 %)."""

import numpy as np
import pytest

from hardprobe.planning import TwoLayerGpPlanner
from hardprobe.planning.layers import HeightLayer, _pool
from hardprobe.planning.scaling import InputScaler
from hardprobe.planning.synthetic import SyntheticSteak


def test_pool_averages_the_rows_of_each_cell_and_counts_them():
    X = np.array([[0.0, 0.0], [2.0, 0.0], [10.0, 10.0], [1.0, 3.0]])
    y = np.array([1.0, 3.0, 5.0, 8.0])
    cells = np.array([[0, 0], [0, 0], [1, 1], [0, 0]])
    X_mean, y_mean, count = _pool(X, y, cells)
    np.testing.assert_allclose(X_mean, [[1.0, 1.0], [10.0, 10.0]])
    np.testing.assert_allclose(y_mean, [4.0, 5.0])
    np.testing.assert_array_equal(count, [3.0, 1.0])


@pytest.fixture(scope="module")
def exact():
    steak = SyntheticSteak()
    cloud = steak.sample(4000, noise=0.002, seed=3)
    top = cloud[cloud[:, 2] > 0.5 * cloud[:, 2].max()]
    top = top[np.abs(steak.top_z(top[:, :2]) - top[:, 2]) < 0.01]
    scaler = InputScaler.from_cloud(cloud)
    e1 = np.random.default_rng(0).uniform([-0.05, -0.03], [0.05, 0.03], (300, 2))
    return top, scaler, e1, HeightLayer(top, scaler, e1, max_kernel_points=300)


def _difference(exact, bin_size: float) -> tuple[float, float, int]:
    """Largest mean difference (m) and relative std difference at E1, and the pooled rows."""
    top, scaler, e1, layer = exact
    pooled = HeightLayer(top, scaler, e1, kernel=layer.kernel, bin_size=bin_size)
    m0, s0, _ = layer.candidate_mean_std()
    m, s, _ = pooled.candidate_mean_std()
    return float(np.max(np.abs(m - m0))), float(np.max(np.abs(s - s0) / s0)), pooled.n_train


def test_cells_far_under_the_length_scale_keep_the_posterior(exact):
    d_mean, d_std, rows = _difference(exact, 0.003)
    assert rows < 0.5 * len(exact[0])  # it pooled
    assert d_mean < 5e-5 and d_std < 2e-3, (d_mean, d_std)


def test_cells_near_the_length_scale_do_not(exact):
    d_mean, d_std, _ = _difference(exact, 0.03)
    assert d_mean > 5e-4 and d_std > 0.05, (d_mean, d_std)


def test_a_bin_size_that_is_not_positive_is_refused(exact):
    top, scaler, e1, layer = exact
    with pytest.raises(ValueError, match="bin_size must be > 0"):
        HeightLayer(top, scaler, e1, kernel=layer.kernel, bin_size=0.0)
    with pytest.raises(ValueError, match="height_bin must be > 0"):
        TwoLayerGpPlanner(SyntheticSteak().sample(400, noise=0.002, seed=0), height_bin=-1e-3)
