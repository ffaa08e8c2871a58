"""A step-aware map of log-hardness for a base material with harder inclusions (issue 12
round 12), the planner's ``hardness_map_model="two_material"``.

A stationary GP on ln k (GP2) can fit a step between two materials only as a smooth bump, or
explain it as noise: its large-noise optimum, where the map is flat and every hard probe is
smoothed away (the palpation phantom, rounds 8-11). This map takes over in that case:

1. :func:`split_materials` decides whether the probed ln k show a base material and a harder
   one: the exact two-class split of the sorted values that minimises the within-class sum of
   squares (1-D 2-means, Otsu's threshold), accepted when each class has at least
   ``MIN_CLASS_PROBES`` probes, the harder class is at most half of them (inclusions in a
   base: on the steaks the split's minority is the few low readings near the seams, not a
   material), the levels differ by at least a factor ``MIN_LEVEL_RATIO``, and their gap is at
   least ``SEPARATION`` times the readings' pooled within-class std. The best split of one
   material's readings does not pass: its gap is about 2.7 within-class stds for a normal
   sample, 3.5 for a uniform one.
2. GP2 has resolved the step when the gap is also at least ``SEPARATION`` times GP2's fitted
   white-noise std; then the map stays GP2's. Only when GP2 explains the step as noise (its
   noise std above a ``SEPARATION``-th of the gap: phantom seeds 7 and 9 of the benchmark,
   0.78 and 0.92 against gaps of 1.9 and 2.4 in ln k) is the map the two-material one. Used
   wherever the probes show two materials, the mixture below was within seed noise of GP2 on
   the phantom and worse on the electronic component and the bag (issue 12 round 12).
3. :class:`TwoMaterialMap` learns where the hard material is by a GP regression on the
   probes' labels (1 hard, 0 base; least-squares classification, Rasmussen & Williams 2006
   §6.5), scikit-learn's :class:`~sklearn.gaussian_process.GaussianProcessRegressor` with
   ``C * RBF(per-axis) + White`` in GP2's scaled principal-axis coordinates and GP2's
   length-scale bounds (:func:`~hardprobe.planning.layers.length_scale_bounds`, from the
   cloud and the probes' spacing). Its prior mean 0 is the base material, so away from the
   hard probes the map returns to the base. P(hard) is its mean held to [0, 1].
   scikit-learn's ``GaussianProcessClassifier`` (Laplace) was measured first and not kept: on
   40 probes its probabilities at the hard probes themselves were 0.4-0.7 (phantom seed 11).
4. Each material's ln k is its own GP regression on its class's probes (the same kernel
   family and bounds, its own hyperparameters): inside one material ln k is smooth, and the
   phantom's inclusions read differently (0.29-0.85 N/mm). The map is the mixture
   p m_hard + (1 - p) m_base (natural-log N/mm), held to the probed range, with the mixture's
   std sqrt(p s_hard^2 + (1 - p) s_base^2 + p (1 - p) (m_hard - m_base)^2).

Otherwise the map is GP2's, unchanged.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, Kernel, WhiteKernel

#: Fewest probes each material needs before the map is split.
MIN_CLASS_PROBES = 2

#: Smallest gap between the two levels, in pooled within-class stds of the readings; GP2 has
#: resolved a step this many of its white-noise stds high.
SEPARATION = 4.0

#: Smallest ratio of the hard to the base level (k, N/mm): a step under 25 % is no material.
MIN_LEVEL_RATIO = 1.25

#: Largest white-noise variance of the label and material GPs (labels of 0 and 1, or the
#: normalised ln k): at most a quarter of the variance, so a fit cannot explain the labels away.
NOISE_MAX = 0.25

#: Fewest probes a material's own GP learns its hyperparameters from (a fixed kernel below).
MIN_FIT_PROBES = 3


@dataclass(frozen=True)
class MaterialSplit:
    """A base material and a harder one found in the probes' ln k (natural-log N/mm).

    Attributes:
        threshold: ln k between the classes (the midpoint of the gap between them).
        base, hard: the mean ln k of each class's probes.
        spread: the readings' pooled within-class std (ln k).
        hard_mask: (n,) True for the probes in the hard class, in probe order.
    """

    threshold: float
    base: float
    hard: float
    spread: float
    hard_mask: np.ndarray


def split_materials(log_hardness: np.ndarray) -> MaterialSplit | None:
    """The two materials in (n,) finite probed ln k (natural-log N/mm), or None when the
    probes do not show a base and a harder material (the test of the module docstring)."""
    y = np.asarray(log_hardness, dtype=float).reshape(-1)
    n = y.size
    if n < 2 * MIN_CLASS_PROBES or not np.all(np.isfinite(y)):
        return None
    s = np.sort(y)
    low = np.arange(max(MIN_CLASS_PROBES, (n + 1) // 2), n - MIN_CLASS_PROBES + 1)
    csum, csq = np.cumsum(s), np.cumsum(s * s)
    low_mean = csum[low - 1] / low
    high_mean = (csum[-1] - csum[low - 1]) / (n - low)
    within = csq[-1] - low * low_mean**2 - (n - low) * high_mean**2
    best = int(np.argmin(within))
    base, hard = float(low_mean[best]), float(high_mean[best])
    spread = float(np.sqrt(max(within[best], 0.0) / (n - 2)))
    gap = hard - base
    if gap < np.log(MIN_LEVEL_RATIO) or gap < SEPARATION * spread:
        return None
    threshold = 0.5 * float(s[low[best] - 1] + s[low[best]])
    return MaterialSplit(threshold, base, hard, spread, y > threshold)


def _kernel(bounds: np.ndarray, fixed: bool = False) -> Kernel:
    """``C * RBF + White`` with per-axis length scales in (3, 2) ``bounds`` (scaled, principal
    axes), starting at each pair's geometric mean; ``fixed`` holds every hyperparameter."""
    bounds = np.asarray(bounds, dtype=float)
    lengths = np.sqrt(bounds[:, 0] * bounds[:, 1])
    if fixed:
        return ConstantKernel(1.0, "fixed") * RBF(lengths, "fixed") + WhiteKernel(0.05, "fixed")
    return ConstantKernel(0.5, (1e-2, 10.0)) * RBF(lengths, bounds) + WhiteKernel(
        1e-2, (1e-4, NOISE_MAX)
    )


def _regression(
    X: np.ndarray, y: np.ndarray, bounds: np.ndarray, seed: int, normalize: bool
) -> GaussianProcessRegressor:
    """A scikit-learn GP regression of (n,) y on (n, 3) scaled X, its hyperparameters learned
    by marginal likelihood from ``MIN_FIT_PROBES`` probes on (a bound reached is accepted)."""
    kernel = _kernel(bounds, fixed=len(y) < MIN_FIT_PROBES)
    gp = GaussianProcessRegressor(kernel, normalize_y=normalize, random_state=seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return gp.fit(X, y)


class TwoMaterialMap:
    """The two-material map of ln k from GP2's probes (see the module docstring).

    Args:
        seed: ``random_state`` of scikit-learn's optimisers.
    """

    def __init__(self, seed: int = 0) -> None:
        self._seed = seed
        self._n: int | None = None
        self._split: MaterialSplit | None = None
        self._models: tuple[GaussianProcessRegressor, ...] = ()

    @property
    def split(self) -> MaterialSplit | None:
        """The materials of the last :meth:`fit`, None when its map is GP2's."""
        return self._split

    def fit(
        self,
        X: np.ndarray,
        log_hardness: np.ndarray,
        bounds_of: Callable[[np.ndarray], np.ndarray],
        gp2_noise: float,
    ) -> bool:
        """Fit to (n, 3) probes X (GP2's scaled principal-axis coordinates) and their (n,) ln k
        (natural-log N/mm); ``bounds_of(X_subset)`` gives GP2's (3, 2) length-scale bounds for
        a subset of the probes, ``gp2_noise`` is GP2's fitted white-noise std (ln k). Returns
        whether the map is the two-material one: two materials in the probes that GP2 has
        not resolved (module docstring). The probes only grow, so it refits only when their
        number changed."""
        y = np.asarray(log_hardness, dtype=float).reshape(-1)
        if y.size != self._n:
            self._n = y.size
            self._split = split_materials(y)
            self._models = ()
            if self._split is not None and (
                self._split.hard - self._split.base >= SEPARATION * gp2_noise
            ):
                self._split = None
            if self._split is not None:
                X = np.asarray(X, dtype=float)
                hard = self._split.hard_mask
                label = _regression(X, hard.astype(float), bounds_of(X), self._seed, False)
                self._models = (label,) + tuple(
                    _regression(X[m], y[m], bounds_of(X[m]), self._seed, True)
                    for m in (~hard, hard)
                )
        return self._split is not None

    def predict(self, X: np.ndarray, low: float, high: float) -> tuple[np.ndarray, np.ndarray]:
        """Mixture mean (held to [``low``, ``high``], the probed range) and std of ln k
        (natural-log N/mm) at (m, 3) scaled points X."""
        if self._split is None:
            raise ValueError(
                "no two-material map (one material, or a step GP2 resolves): the map is GP2's"
            )
        X = np.asarray(X, dtype=float)
        label, base, hard = self._models
        p = np.clip(label.predict(X), 0.0, 1.0)
        m0, s0 = base.predict(X, return_std=True)
        m1, s1 = hard.predict(X, return_std=True)
        m0, m1 = np.clip(m0, low, high), np.clip(m1, low, high)
        mean = p * m1 + (1.0 - p) * m0
        var = p * s1**2 + (1.0 - p) * s0**2 + p * (1.0 - p) * (m1 - m0) ** 2
        return mean, np.sqrt(var)
