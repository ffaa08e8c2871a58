"""GP2's hyperparameter search: scikit-learn's own, and the second start of issue 12 round 11
(``hardness_extra_start="short"``). Round 11's other fit options (the leave-one-out objective
and selection, a noise prior, the ``small_noise`` start) measured worse and were removed in
round 12; their numbers are in docs/measurements.md."""

import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel
from test_planner_lattice import PHANTOM, _phantom_layer

from hardprobe.planning import TwoLayerGpPlanner
from hardprobe.planning.kernels import learn_kernel
from hardprobe.planning.synthetic import SyntheticSteak


def _data(n=14, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1.0, 1.0, (n, 3))
    return X, np.sin(3.0 * X[:, 0]) + 0.1 * rng.normal(size=n)


def _search_start():
    return ConstantKernel(0.5, (1e-3, 4.0)) * RBF([0.3] * 3, (0.01, 10.0)) + WhiteKernel(
        0.5, (1e-4, 1.0)
    )


@pytest.mark.filterwarnings("ignore::sklearn.exceptions.ConvergenceWarning")
def test_the_search_is_scikit_learns():
    X, y = _data(n=20, seed=2)
    plain, lml = learn_kernel(X, y, _search_start(), return_likelihood=True)
    gpr = GaussianProcessRegressor(_search_start(), random_state=0).fit(X, y)
    np.testing.assert_array_equal(plain.theta, gpr.kernel_.theta)
    assert lml == gpr.log_marginal_likelihood_value_


def test_short_start_finds_the_phantoms_small_noise_optimum_by_its_likelihood():
    """From the fixed start GP2's fit to the phantom's seed-2 probes ends in the flat
    large-noise optimum; from the short start the search ends in a small-noise one with a
    larger marginal likelihood, kept by the likelihood itself, that predicts the hard probes."""
    cold, short = _phantom_layer(), _phantom_layer(extra_start="short")
    assert cold.noise_std() > 0.5
    assert short.noise_std() < 0.2
    c = cold.learned_at()
    y = cold._output(c).forward(np.array(cold._y[:c]))
    X = np.array(cold._X[:c])
    gpr = GaussianProcessRegressor(cold.kernel, optimizer=None).fit(X, y)
    assert gpr.log_marginal_likelihood(short.kernel.theta) > (
        gpr.log_marginal_likelihood_value_ + 1.0
    )
    hard = PHANTOM[:, 3] > 0.3
    predicted = np.exp(short.predict(PHANTOM[hard, :3])[0])
    np.testing.assert_allclose(predicted, PHANTOM[hard, 3], rtol=0.35)


def test_planner_passes_the_extra_start_and_refuses_bad_ones():
    cloud = SyntheticSteak().sample(800, noise=0.002, seed=1)
    planner = TwoLayerGpPlanner(cloud, 3, 5, hardness_extra_start="short", max_kernel_points=200)
    assert planner._gp2._extra_start == "short"
    for removed in ("long", "small_noise"):
        with pytest.raises(ValueError, match="unknown extra_start"):
            TwoLayerGpPlanner(cloud, 3, 5, hardness_extra_start=removed, max_kernel_points=200)
