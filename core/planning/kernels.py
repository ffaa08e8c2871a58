"""The planner's covariance functions: ``ConstantKernel * RBF + WhiteKernel`` (scikit-learn).

Both layers use the paper's RBF kernel (Sec. II-B.1) with a learned signal variance and a
white-noise term. Inputs are scaled to the object's size and outputs normalised before
they reach a kernel (see :mod:`hardprobe.planning.scaling`), so the bounds below are in
those unit-free coordinates: a length scale of 0.1 is a tenth of the object's largest
bounding-box side.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.optimize
from scipy.linalg import cho_solve, cholesky
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, Kernel, Sum, WhiteKernel

#: scikit-learn's default ``alpha``: jitter added to every training row's variance.
JITTER = 1e-10

#: What a hyperparameter search maximises (and what chooses among its starts): the log
#: marginal likelihood, or the leave-one-out log predictive probability
#: (:func:`loo_log_predictive`).
OBJECTIVES: tuple[str, ...] = ("likelihood", "loo")


def initial_kernel(
    length_scale: float = 0.3,
    length_scale_bounds: tuple[float, float] = (0.01, 10.0),
    noise_level: float = 0.5,
    noise_bounds: tuple[float, float] = (1e-6, 1.0),
    signal_bounds: tuple[float, float] = (1e-3, 1e3),
) -> Kernel:
    """Unfitted ``C * RBF + White`` kernel in scaled units, the optimiser's starting point.

    It starts with the (unit) output variance split evenly between signal and noise: from
    a small initial noise the optimiser often slides into the flat all-noise optimum
    (seen on the synthetic steak's top with 300-point subsamples).
    """
    return ConstantKernel(0.5, signal_bounds) * RBF(
        length_scale, length_scale_bounds
    ) + WhiteKernel(noise_level, noise_bounds)


@dataclass(frozen=True)
class NoisePrior:
    """A lognormal prior on a ``signal + WhiteKernel`` kernel's white-noise std sigma:
    ln sigma ~ N(ln ``median``, ``width`` ** 2), sigma in the kernel's (scaled) output units,
    ``width`` in natural-log units."""

    median: float
    width: float

    def __post_init__(self) -> None:
        for name in ("median", "width"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"the noise prior's {name} must be > 0, got {value}")

    def log_density(self, log_noise_level: float) -> tuple[float, float]:
        """Log prior density (up to a constant) at theta = ln(sigma^2), the WhiteKernel's
        hyperparameter, and its derivative with respect to theta."""
        z = (0.5 * log_noise_level - np.log(self.median)) / self.width
        return float(-0.5 * z * z), float(-0.5 * z / self.width)


def loo_log_predictive(
    kernel: Kernel,
    X: np.ndarray,
    y: np.ndarray,
    *,
    alpha: float = JITTER,
    eval_gradient: bool = False,
) -> float | tuple[float, np.ndarray]:
    """Leave-one-out log predictive probability sum_i log p(y_i | X, y_-i, kernel) of an exact
    zero-mean GP, in closed form (Rasmussen & Williams 2006, eqs. 5.10-5.13; Sundararajan &
    Keerthi 2001): with K = kernel(X) + alpha I, the mean and variance of y_i predicted from the
    other rows are y_i - [K^-1 y]_i / [K^-1]_ii and 1 / [K^-1]_ii (the white noise included).
    With ``eval_gradient`` also its gradient with respect to ``kernel.theta`` (log
    hyperparameters). Raises ``numpy.linalg.LinAlgError`` if K is not positive definite.
    """
    y = np.asarray(y, dtype=float).reshape(-1)
    if eval_gradient:
        K, dK = kernel(X, eval_gradient=True)
    else:
        K = kernel(X)
    K[np.diag_indices_from(K)] += alpha
    factor = (cholesky(K, lower=True, check_finite=False), True)
    K_inv = cho_solve(factor, np.eye(y.size), check_finite=False)
    a = K_inv @ y
    d = np.diag(K_inv)
    value = float(np.sum(0.5 * np.log(d) - 0.5 * a * a / d) - 0.5 * y.size * np.log(2 * np.pi))
    if not eval_gradient:
        return value
    grad = np.empty(dK.shape[2])
    for j in range(dK.shape[2]):
        Z = K_inv @ dK[:, :, j]
        grad[j] = np.sum((a * (Z @ a) - 0.5 * (1.0 + a * a / d) * np.sum(Z * K_inv, axis=1)) / d)
    return value, grad


def _search(
    X: np.ndarray,
    y: np.ndarray,
    kernel: Kernel,
    objective: str,
    noise_prior: NoisePrior | None,
    select: str,
) -> Callable:
    """A scikit-learn ``optimizer`` callable: L-BFGS-B on the negative ``objective`` (plus the
    negative log ``noise_prior``), returning the end point and the negative ``select``
    criterion there (with the prior's term too), by which scikit-learn keeps one of its
    restarts. The noise is the last hyperparameter of ``kernel`` (``signal + WhiteKernel``)."""
    split_noise(kernel)

    def prior(theta: np.ndarray) -> tuple[float, np.ndarray]:
        grad = np.zeros_like(theta)
        if noise_prior is None:
            return 0.0, grad
        value, grad[-1] = noise_prior.log_density(theta[-1])
        return value, grad

    def criterion(obj_func: Callable, name: str, theta: np.ndarray) -> tuple[float, np.ndarray]:
        """The negative of criterion ``name`` (with the prior) at theta, and its gradient."""
        if name == "likelihood":
            value, grad = obj_func(theta, eval_gradient=True)
        else:
            try:
                loo, loo_grad = loo_log_predictive(
                    kernel.clone_with_theta(theta), X, y, eval_gradient=True
                )
            except np.linalg.LinAlgError:
                return np.inf, np.zeros_like(theta)
            value, grad = -loo, -loo_grad
        log_prior, prior_grad = prior(theta)
        return value - log_prior, grad - prior_grad

    def optimizer(
        obj_func: Callable, initial_theta: np.ndarray, bounds: np.ndarray
    ) -> tuple[np.ndarray, float]:
        result = scipy.optimize.minimize(
            lambda theta: criterion(obj_func, objective, theta),
            initial_theta,
            method="L-BFGS-B",
            jac=True,
            bounds=bounds,
        )
        theta = result.x
        return theta, (result.fun if select == objective else criterion(obj_func, select, theta)[0])

    return optimizer


def learn_kernel(
    X: np.ndarray,
    y: np.ndarray,
    kernel: Kernel,
    *,
    max_points: int = 500,
    seed: int = 0,
    n_restarts: int = 0,
    return_likelihood: bool = False,
    objective: str = "likelihood",
    noise_prior: NoisePrior | None = None,
    select: str | None = None,
) -> Kernel | tuple[Kernel, float]:
    """Fit ``kernel``'s hyperparameters by scikit-learn's marginal-likelihood optimiser.

    At most ``max_points`` rows are used, drawn without replacement with ``seed``, because
    the optimiser costs O(n^3) per iteration (docs/design.md §6). Returns the fitted kernel.
    The bounds are part of the model, so a hyperparameter ending on one (common with a
    handful of probes) is accepted without scikit-learn's ConvergenceWarning. With
    ``return_likelihood`` also the fit's criterion (of the rows it used): the log marginal
    likelihood by default.

    ``objective`` (one of ``OBJECTIVES``) is what the search maximises, ``noise_prior`` a
    prior on the white-noise std added to it (a MAP fit; ``kernel`` must be
    ``signal + WhiteKernel``), and ``select`` (default: the objective) the criterion, with the
    prior, that chooses among the starts (the given one and ``n_restarts`` random ones) and
    is returned. With the defaults it is exactly scikit-learn's own search.
    """
    X = np.asarray(X, dtype=float)
    y = np.asarray(y, dtype=float).reshape(-1)
    if X.ndim != 2 or X.shape[0] != y.shape[0]:
        raise ValueError(f"X must be (n, d) and y (n,), got {X.shape} and {y.shape}")
    if X.shape[0] < 2:
        raise ValueError(f"learning a kernel needs at least 2 points, got {X.shape[0]}")
    if max_points < 2:
        raise ValueError(f"max_points must be >= 2, got {max_points}")
    select = objective if select is None else select
    for name, value in (("objective", objective), ("select", select)):
        if value not in OBJECTIVES:
            raise ValueError(f"unknown {name} {value!r}; expected one of {OBJECTIVES}")
    rng = np.random.default_rng(seed)
    if X.shape[0] > max_points:
        rows = np.sort(rng.choice(X.shape[0], size=max_points, replace=False))
        X, y = X[rows], y[rows]
    optimizer = "fmin_l_bfgs_b"
    if (objective, select, noise_prior) != ("likelihood", "likelihood", None):
        optimizer = _search(X, y, kernel, objective, noise_prior, select)
    gpr = GaussianProcessRegressor(
        kernel=kernel,
        optimizer=optimizer,
        n_restarts_optimizer=n_restarts,
        random_state=seed,
        normalize_y=False,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        gpr.fit(X, y)
    if return_likelihood:
        return gpr.kernel_, float(gpr.log_marginal_likelihood_value_)
    return gpr.kernel_


def split_noise(kernel: Kernel) -> tuple[Kernel, float]:
    """Split ``signal + WhiteKernel`` into the signal kernel and the white-noise variance."""
    if not (isinstance(kernel, Sum) and isinstance(kernel.k2, WhiteKernel)):
        raise ValueError(f"expected a kernel of the form signal + WhiteKernel, got {kernel}")
    return kernel.k1, float(kernel.k2.noise_level)


def with_noise(signal: Kernel, noise_level: float) -> Kernel:
    """``signal + WhiteKernel(noise_level)`` with the noise held fixed."""
    if not noise_level > 0.0:
        raise ValueError(f"noise_level must be > 0, got {noise_level}")
    return signal + WhiteKernel(noise_level, noise_level_bounds="fixed")
