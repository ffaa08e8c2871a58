"""GP2's hyperparameter-fit options of issue 12 round 11: the leave-one-out objective and
selection (``hardness_objective``, ``hardness_select``), the lognormal noise prior
(``hardness_noise_prior``) and a second start of the search (``hardness_extra_start``)."""

import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel
from test_planner_lattice import PHANTOM, _layer, _noise_std, _phantom_layer

from hardprobe.planning import TwoLayerGpPlanner
from hardprobe.planning.kernels import NoisePrior, learn_kernel, loo_log_predictive
from hardprobe.planning.synthetic import SyntheticSteak


def _data(n=14, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1.0, 1.0, (n, 3))
    return X, np.sin(3.0 * X[:, 0]) + 0.1 * rng.normal(size=n)


def _kernel():
    return ConstantKernel(0.7) * RBF([0.3, 0.5, 0.8]) + WhiteKernel(0.05)


def _search_start():
    return ConstantKernel(0.5, (1e-3, 4.0)) * RBF([0.3] * 3, (0.01, 10.0)) + WhiteKernel(
        0.5, (1e-4, 1.0)
    )


def test_loo_log_predictive_equals_a_brute_force_leave_one_out_refit():
    X, y = _data()
    kernel = _kernel()
    brute = 0.0
    for i in range(len(y)):
        rest = np.arange(len(y)) != i
        gp = GaussianProcessRegressor(kernel, optimizer=None).fit(X[rest], y[rest])
        mean, std = gp.predict(X[i : i + 1], return_std=True)
        brute += -0.5 * np.log(2 * np.pi * std[0] ** 2) - (y[i] - mean[0]) ** 2 / (2 * std[0] ** 2)
    np.testing.assert_allclose(loo_log_predictive(kernel, X, y), brute, rtol=1e-8)


def test_loo_gradient_matches_finite_differences():
    X, y = _data(seed=1)
    kernel = _kernel()
    _, grad = loo_log_predictive(kernel, X, y, eval_gradient=True)
    eps, theta = 1e-6, kernel.theta
    numeric = [
        (
            loo_log_predictive(kernel.clone_with_theta(theta + eps * e), X, y)
            - loo_log_predictive(kernel.clone_with_theta(theta - eps * e), X, y)
        )
        / (2 * eps)
        for e in np.eye(theta.size)
    ]
    np.testing.assert_allclose(grad, numeric, rtol=1e-5, atol=1e-7)


@pytest.mark.filterwarnings("ignore::sklearn.exceptions.ConvergenceWarning")
def test_default_search_is_scikit_learns_and_loo_search_maximises_loo():
    X, y = _data(n=20, seed=2)
    plain, lml = learn_kernel(X, y, _search_start(), return_likelihood=True)
    gpr = GaussianProcessRegressor(_search_start(), random_state=0).fit(X, y)
    np.testing.assert_array_equal(plain.theta, gpr.kernel_.theta)
    assert lml == gpr.log_marginal_likelihood_value_
    loo_fit, loo_value = learn_kernel(
        X, y, _search_start(), objective="loo", return_likelihood=True
    )
    np.testing.assert_allclose(loo_value, loo_log_predictive(loo_fit, X, y), rtol=1e-9)
    assert loo_value > loo_log_predictive(plain, X, y) + 0.1
    # select="loo" keeps the likelihood's optimum and reports its LOO value.
    chosen, value = learn_kernel(X, y, _search_start(), select="loo", return_likelihood=True)
    np.testing.assert_allclose(chosen.theta, plain.theta, rtol=1e-9)
    np.testing.assert_allclose(value, loo_log_predictive(plain, X, y), rtol=1e-9)
    with pytest.raises(ValueError, match="unknown objective"):
        learn_kernel(X, y, _search_start(), objective="cv")


def test_noise_prior_density_and_a_tight_prior_sets_the_noise():
    prior = NoisePrior(0.1, 0.5)
    for theta in (-6.0, np.log(0.01), 0.3):
        eps = 1e-6
        numeric = (prior.log_density(theta + eps)[0] - prior.log_density(theta - eps)[0]) / (
            2 * eps
        )
        np.testing.assert_allclose(prior.log_density(theta)[1], numeric, rtol=1e-6, atol=1e-9)
    assert prior.log_density(2 * np.log(0.1)) == (0.0, 0.0)
    X, y = _data(n=20, seed=3)
    tight = learn_kernel(X, y, _search_start(), noise_prior=NoisePrior(0.3, 0.01))
    np.testing.assert_allclose(np.sqrt(tight.k2.noise_level), 0.3, rtol=0.05)
    with pytest.raises(ValueError, match="width"):
        NoisePrior(0.1, 0.0)


def test_short_start_finds_the_phantoms_small_noise_optimum_by_its_likelihood():
    """From the fixed start GP2's fit to the phantom's seed-2 probes ends in the flat
    large-noise optimum; from the short start the search ends in a small-noise one with a
    larger marginal likelihood, kept by the likelihood itself; the LOO objective and the
    noise prior (width 0.5) also end with a small noise."""
    layers = {
        "cold": _phantom_layer(),
        "short": _phantom_layer(extra_start="short"),
        "small_noise": _phantom_layer(extra_start="small_noise"),
        "loo": _phantom_layer(objective="loo"),
        "prior": _phantom_layer(noise_prior=0.1, noise_prior_width=0.5),
    }
    noise = {name: _noise_std(layer) for name, layer in layers.items()}
    assert noise["cold"] > 0.5, noise
    assert max(noise[name] for name in layers if name != "cold") < 0.2, noise
    c = layers["cold"].learned_at()
    y = layers["cold"]._output(c).forward(np.array(layers["cold"]._y[:c]))
    X = np.array(layers["cold"]._X[:c])
    gpr = GaussianProcessRegressor(layers["cold"].kernel, optimizer=None).fit(X, y)
    assert gpr.log_marginal_likelihood(layers["short"].kernel.theta) > (
        gpr.log_marginal_likelihood_value_ + 1.0
    )
    hard = PHANTOM[:, 3] > 0.3
    for name in ("short", "small_noise", "loo", "prior"):
        predicted = np.exp(layers[name].predict(PHANTOM[hard, :3])[0])
        np.testing.assert_allclose(predicted, PHANTOM[hard, 3], rtol=0.35, err_msg=name)


def test_noise_prior_still_lets_pure_noise_be_noise():
    """Readings that are noise about one value (std 0.5 in ln k): the MAP fit with a prior at
    0.1 (width 1) still fits a large noise, unlike a hard cap."""
    rng = np.random.default_rng(4)
    layer = _layer(noise_prior=0.1)
    for x, y in rng.uniform([-0.05, -0.03], [0.05, 0.03], (30, 2)):
        layer.add(np.array([x, y, 0.02]), 0.1 * np.exp(0.5 * rng.normal()))
    assert _noise_std(layer) > 0.3


def test_planner_passes_the_fit_options_and_refuses_bad_ones():
    cloud = SyntheticSteak().sample(800, noise=0.002, seed=1)
    planner = TwoLayerGpPlanner(
        cloud,
        3,
        5,
        hardness_objective="loo",
        hardness_select="likelihood",
        hardness_noise_prior=0.1,
        hardness_noise_prior_width=0.5,
        hardness_extra_start="short",
        max_kernel_points=200,
    )
    gp2 = planner._gp2
    assert (gp2._objective, gp2._select, gp2._extra_start) == ("loo", "likelihood", "short")
    assert gp2._noise_prior == NoisePrior(0.1, 0.5)
    with pytest.raises(ValueError, match="unknown objective"):
        TwoLayerGpPlanner(cloud, 3, 5, hardness_objective="cv", max_kernel_points=200)
    with pytest.raises(ValueError, match="unknown select"):
        TwoLayerGpPlanner(cloud, 3, 5, hardness_select="max", max_kernel_points=200)
    with pytest.raises(ValueError, match="unknown extra_start"):
        TwoLayerGpPlanner(cloud, 3, 5, hardness_extra_start="long", max_kernel_points=200)
    with pytest.raises(ValueError, match="median"):
        TwoLayerGpPlanner(cloud, 3, 5, hardness_noise_prior=-0.1, max_kernel_points=200)
