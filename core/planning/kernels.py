"""The planner's covariance functions: ``ConstantKernel * RBF + WhiteKernel`` (scikit-learn).

Both layers use the paper's RBF kernel (Sec. II-B.1) with a learned signal variance and a
white-noise term. Inputs are scaled to the object's size and outputs normalised before
they reach a kernel (see :mod:`hardprobe.planning.scaling`), so the bounds below are in
those unit-free coordinates: a length scale of 0.1 is a tenth of the object's largest
bounding-box side.
"""

from __future__ import annotations

import warnings

import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, Kernel, Sum, WhiteKernel

#: scikit-learn's default ``alpha``: jitter added to every training row's variance.
JITTER = 1e-10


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


def learn_kernel(
    X: np.ndarray,
    y: np.ndarray,
    kernel: Kernel,
    *,
    max_points: int = 500,
    seed: int = 0,
    n_restarts: int = 0,
    return_likelihood: bool = False,
) -> Kernel | tuple[Kernel, float]:
    """Fit ``kernel``'s hyperparameters by scikit-learn's marginal-likelihood optimiser.

    At most ``max_points`` rows are used, drawn without replacement with ``seed``, because
    the optimiser costs O(n^3) per iteration (docs/design.md §6). Returns the fitted kernel.
    The bounds are part of the model, so a hyperparameter ending on one (common with a
    handful of probes) is accepted without scikit-learn's ConvergenceWarning. With
    ``return_likelihood`` also the fit's log marginal likelihood (of the rows it used).
    """
    X = np.asarray(X, dtype=float)
    y = np.asarray(y, dtype=float).reshape(-1)
    if X.ndim != 2 or X.shape[0] != y.shape[0]:
        raise ValueError(f"X must be (n, d) and y (n,), got {X.shape} and {y.shape}")
    if X.shape[0] < 2:
        raise ValueError(f"learning a kernel needs at least 2 points, got {X.shape[0]}")
    if max_points < 2:
        raise ValueError(f"max_points must be >= 2, got {max_points}")
    rng = np.random.default_rng(seed)
    if X.shape[0] > max_points:
        rows = np.sort(rng.choice(X.shape[0], size=max_points, replace=False))
        X, y = X[rows], y[rows]
    gpr = GaussianProcessRegressor(
        kernel=kernel,
        optimizer="fmin_l_bfgs_b",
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
