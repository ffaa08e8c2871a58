"""The two Gaussian-process layers of Algorithm 1, each on top of an exact GP engine.

GP1 (:class:`HeightLayer`) models the top surface z = f(x, y); GP2
(:class:`HardnessLayer`) models log-hardness ln k = h(x, y, z). Both work in the unit-free
coordinates of :mod:`hardprobe.planning.scaling` and return world-frame values (m, or
natural-log N/mm).

Noise model of GP1 (beyond the paper, which uses one noise level): the raw cloud's points
carry the camera noise learned by the white-noise term on the raw top surface, while a
probe's height is known to ``probe_noise`` (m), far better (UR5e repeatability 0.03 mm,
paper Sec. III-A). The engine's kernel is ``C * RBF + White(probe variance)`` and raw rows
get the difference as scikit-learn's per-row ``alpha``, so probes pin the surface where
they touch it and the std acquisition stops returning to probed places. The default
0.2 mm assumes the contact point is corrected for the force threshold's penetration into
soft objects (up to ~1 mm, docs/design.md §5); raise it when it is not.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.spatial import cKDTree
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, Kernel, Matern, WhiteKernel

from hardprobe.planning.gp_engine import IncrementalGp
from hardprobe.planning.kernels import (
    JITTER,
    initial_kernel,
    learn_kernel,
    split_noise,
    with_noise,
)
from hardprobe.planning.scaling import InputScaler, OutputScaler

#: A GP backend constructor: (kernel, X, y, alpha, candidates) -> IncrementalGp-like object.
Backend = Callable[..., IncrementalGp]


class HeightLayer:
    """GP1: the top surface z = f(x, y), trained on raw top-surface points plus ``z-`` probes.

    Args:
        top_points: (n0, 3) raw top-surface samples (m).
        scaler: the object's input scaling.
        candidates_xy: (m, 2) exploration space E1 (m) whose posterior is tracked.
        kernel: fitted ``C * RBF + White`` kernel in scaled units; learned when None.
        probe_noise: standard deviation of a probed height (m).
        max_kernel_points: size of the seeded subsample the kernel is learned on.
        seed: seed of that subsample.
        backend: GP engine class (the fast engine or the scikit-learn reference).
        bin_size: side (m) of the x-y grid cells the raw points are pooled in before the
            posterior is factored (the kernel is learned on the raw points): one row a cell at
            its points' mean x-y and height, with the camera variance over the count, the
            posterior of k noisy samples of one place. Exact while the cells are far under the
            length scale; None factors every raw point (O(n0^3)).
    """

    def __init__(
        self,
        top_points: np.ndarray,
        scaler: InputScaler,
        candidates_xy: np.ndarray,
        *,
        kernel: Kernel | None = None,
        probe_noise: float = 2e-4,
        max_kernel_points: int = 500,
        seed: int = 0,
        backend: Backend = IncrementalGp,
        bin_size: float | None = None,
    ) -> None:
        if not probe_noise > 0.0:
            raise ValueError(f"probe_noise must be > 0 (m), got {probe_noise}")
        self.scaler = scaler
        self.output = OutputScaler.from_values(top_points[:, 2], min_scale=1e-4, fallback=1e-2)
        X0 = scaler.xy(top_points[:, :2])
        y0 = self.output.forward(top_points[:, 2])
        if kernel is None:
            kernel = learn_kernel(X0, y0, initial_kernel(), max_points=max_kernel_points, seed=seed)
        self.kernel = kernel
        signal, camera_var = split_noise(kernel)
        self.probe_var = (probe_noise / self.output.scale) ** 2
        count = np.ones(len(y0))
        if bin_size is not None:
            if not bin_size > 0.0:
                raise ValueError(f"bin_size must be > 0 (m) or None, got {bin_size}")
            X0, y0, count = _pool(X0, y0, np.floor(top_points[:, :2] / bin_size))
        self._gp = backend(
            with_noise(signal, self.probe_var),
            X0,
            y0,
            np.maximum(camera_var / count - self.probe_var, 0.0) + JITTER,
            candidates=scaler.xy(candidates_xy),
        )
        self._pending: list[tuple[np.ndarray, float]] = []

    @property
    def n_train(self) -> int:
        return self._gp.n_train + len(self._pending)

    def add_at_candidate(self, j: int, z: float) -> None:
        """A probed height z (m) at candidate j of E1 (the O(n m) update)."""
        self.flush()
        self._gp.append_candidate(j, float(self.output.forward(z)))

    def add(self, xy: np.ndarray, z: float, lazy: bool = False) -> None:
        """A probed height z (m) at xy (m); with ``lazy`` it is absorbed on the next query."""
        if lazy:
            self._pending.append((np.asarray(xy, dtype=float).reshape(2), float(z)))
        else:
            self.flush()
            self._gp.append(self.scaler.xy(xy), float(self.output.forward(z)))

    def flush(self) -> None:
        """Absorb the queued heights (O(n0^2) each)."""
        for xy, z in self._pending:
            self._gp.append(self.scaler.xy(xy), float(self.output.forward(z)))
        self._pending.clear()

    def release_candidates(self) -> None:
        self._gp.release_candidates()

    def candidate_mean_std(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Height mean, predictive std and latent (noise-free) std at E1, all in m."""
        self.flush()
        mean, std = self._gp.candidate_mean_std()
        latent = np.sqrt(np.maximum(std**2 - self.probe_var, 0.0))
        return (
            self.output.mean_back(mean),
            self.output.std_back(std),
            self.output.std_back(latent),
        )

    def predict(
        self, xy: np.ndarray, return_std: bool = True
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Height mean and predictive std (m) at (m, 2) points xy (m)."""
        self.flush()
        mean, std = self._gp.predict(self.scaler.xy(xy), return_std=return_std)
        return self.output.mean_back(mean), None if std is None else self.output.std_back(std)


def _pool(X: np.ndarray, y: np.ndarray, cells: np.ndarray):
    """The rows of (n, d) X and (n,) y averaged per distinct row of ``cells`` (n, k), with the
    count of each: (c, d), (c,), (c,)."""
    _, rows, count = np.unique(cells, axis=0, return_inverse=True, return_counts=True)
    rows = rows.reshape(-1)
    X_mean = np.zeros((count.size, X.shape[1]))
    np.add.at(X_mean, rows, X)
    y_mean = np.bincount(rows, weights=y, minlength=count.size)
    return X_mean / count[:, None], y_mean / count, count.astype(float)


def default_hardness_kernel() -> Kernel:
    """Kernel used before GP2 has enough probes to learn one (scaled units)."""
    return ConstantKernel(1.0, "fixed") * RBF(0.25, "fixed") + WhiteKernel(0.05, "fixed")


#: GP2's shortest length scale is at least this fraction of the probes' median spacing.
PROBE_SPACING_FRACTION = 0.5

#: Starts of GP2's hyperparameter search besides the fixed one (:func:`hardness_kernel_init`).
EXTRA_STARTS: tuple[str, ...] = ("short",)

#: Covariance functions GP2 may use: the paper's RBF and Matern 5/2.
HARDNESS_KERNELS: tuple[str, ...] = ("rbf", "matern52")


def length_scale_bounds(
    candidates: np.ndarray, probes: np.ndarray | None = None, floor: np.ndarray | None = None
) -> np.ndarray:
    """(3, 2) per-axis bounds of GP2's length scales (scaled, principal axes).

    Lower: twice the cloud's median point spacing, the smallest feature the cloud resolves,
    and at least ``PROBE_SPACING_FRACTION`` of the probes' median nearest-neighbour distance
    when (>= 2) ``probes`` are given: a length scale much shorter than the probes' spacing is
    not seen by the data, and the marginal likelihood drives it to the floor along the axis the
    probes sample least (stripes along the other axis). Upper: twice the object's extent along
    the axis (at least the lower bound's double), past which the field is flat along it.
    ``floor`` (3,) (scaled), when given, raises each axis's lower bound to at least its entry.
    """
    c = np.asarray(candidates, dtype=float)
    low = max(2.0 * _median_spacing(c), 1e-3)
    if probes is not None and len(probes) >= 2:
        low = max(low, PROBE_SPACING_FRACTION * _median_spacing(np.asarray(probes, dtype=float)))
    lows = np.full(3, low)
    if floor is not None:
        lows = np.maximum(lows, np.asarray(floor, dtype=float).reshape(3))
    span = np.ptp(c, axis=0) if c.shape[0] else np.zeros(3)
    return np.column_stack([lows, np.maximum(2.0 * span, 2.0 * lows)])


def _median_spacing(points: np.ndarray) -> float:
    """Median distance from each of (n, d) points to its nearest other one (0 below 2)."""
    if points.shape[0] < 2:
        return 0.0
    return float(np.median(cKDTree(points).query(points, k=2)[0][:, 1]))


def hardness_kernel_init(
    bounds: np.ndarray, kind: str = "rbf", noise_max: float = 1.0, start: str | None = None
) -> Kernel:
    """Starting point and bounds of GP2's hyperparameter search (scaled units).

    Per-axis (ARD) length scales in the principal axes within ``bounds`` (3, 2), starting at
    each pair's geometric mean. ``start`` (one of ``EXTRA_STARTS``) moves the starting point:
    ``short`` to a signal variance of 1, a white noise of 0.01 (a tenth of the probes' spread
    as its std) and length scales of twice their lower bound (the probes' median spacing when
    that sets the bound, at most the upper one): starts in the
    basin where the probes are fitted, which the search from the fixed start can miss for a
    flat large-noise optimum. The signal variance is at most 4 (a prior std of two spreads
    of the probes' ln k): two clusters of probes a factor 100 apart were otherwise fitted by
    the bound of 1000 with a long length scale, and the lognormal mean away from the probes
    reached 1e21 N/mm (cosmetic bag, ``travel``, seed 3 of the benchmark). The white
    noise is at most ``noise_max`` (scaled variance, at least twice its 1e-4 floor).
    """
    if kind not in HARDNESS_KERNELS:
        raise ValueError(f"unknown hardness kernel {kind!r}; expected one of {HARDNESS_KERNELS}")
    if start is not None and start not in EXTRA_STARTS:
        raise ValueError(f"unknown start {start!r}; expected one of {EXTRA_STARTS} or None")
    bounds = np.asarray(bounds, dtype=float)
    if start is None:
        lengths = np.sqrt(bounds[:, 0] * bounds[:, 1])
    else:
        lengths = np.minimum(2.0 * bounds[:, 0], bounds[:, 1])
    shape = RBF(lengths, bounds) if kind == "rbf" else Matern(lengths, bounds, nu=2.5)
    high = max(min(float(noise_max), 1.0), 2e-4)
    signal, noise = (0.5, min(0.5, high)) if start is None else (1.0, min(1e-2, high))
    return ConstantKernel(signal, (1e-3, 4.0)) * shape + WhiteKernel(noise, (1e-4, high))


class HardnessLayer:
    """GP2: log-hardness ln k = h(x, y, z), k in N/mm, trained on the probes (the set T2).

    The kernel is ``C * K + White`` with K an RBF or Matern 5/2 with per-axis length scales in
    the cloud's principal axes (:func:`length_scale_bounds`). The predicted ln k is held to
    the probed range (the smallest to the largest ln k probed): between two clusters of probes
    the posterior mean can overshoot both, and no reading supports a value outside what was
    measured. The output offset (the GP's constant mean) is the probes' median ln k, not their
    mean: away from the probes the map returns to the material most probes read, so a few
    hard inclusions in a soft pad do not lift the pad's prediction (the phantom's material
    NRMSE after 40 probes, 2 seeds, with the mean / the median and the probe-spacing floor:
    ``paper`` 0.217 / 0.201, the first hybrid 0.237 / 0.135; BENCHMARKS.md section 6).

    Hyperparameters and output normalisation are learned on the first c probes, for c in
    ``min_learn_points, min_learn_points + relearn_every, ...``, each time from the same
    starting kernel, and held fixed until the next such c. So the model after n probes is
    a function of those n probes alone, whenever it is queried. Below ``min_learn_points``
    probes :func:`default_hardness_kernel` is used.

    Args:
        scaler: the object's input scaling.
        candidates: (n, 3) exploration space E2 = T0 (m) whose posterior is tracked.
        relearn_every: probes between hyperparameter re-fits.
        min_learn_points: probes needed for the first fit.
        seed: ``random_state`` of scikit-learn's optimiser restarts.
        n_restarts: optimiser restarts per fit.
        backend: GP engine class.
        kernel: ``rbf`` or ``matern52``.
        length_floor: (3,) shortest length scale per principal axis (m), or None for the
            data-derived bounds of :func:`length_scale_bounds` alone.
        warm_start: each fit after the first also starts the search from the previous fit's
            hyperparameters (clipped to the new bounds) and keeps whichever of the two ends
            has the larger log marginal likelihood. The previous fit is the one at
            c - ``relearn_every`` probes, computed first if it was not queried, so the
            model stays a function of the first c probes alone.
            Off by default: from the fixed start alone the search can end in a flat
            large-noise optimum that smooths every hard probe away (the phantom, issue 12
            round 10: noise 0.65-0.98 of the normalised variance, x-y length scales at their
            upper bound, after a fit five probes earlier with noise 0.09).
        noise_max: the largest std (natural-log units, ln k) of a reading about the map
            that the white-noise term may take, or None (the default) for the scaled
            variance's bound of 1 (all the probes' spread). It is the spread of repeated
            readings of one place, a property of the probe, not of the object: with it the
            marginal likelihood cannot explain a few hard probes in a soft pad as noise
            (the phantom's large-noise optimum).
        noise_refit: a fit whose white-noise std (ln k) exceeds this is replaced by the fit
            with the noise bounded by it, or None (the default: kept). Unlike ``noise_max``
            it leaves every fit under the bound as it is (the same search from the same
            start), so objects whose fits never reach it keep their maps exactly.
        extra_start: the search also starts from this point (one of ``EXTRA_STARTS``,
            :func:`hardness_kernel_init`'s ``start``), or None (the default: the fixed start
            only); the end with the larger log marginal likelihood is kept. ``short`` helps
            the phantom (15 seeds: 0.162 -> 0.138, IoU 0.45 -> 0.57) but finds
            short-length-scale optima with a larger likelihood that are worse maps on the
            cooked steak and the bag in 3 of 30 seeds (issue 12 round 11), so it is off by
            default.
    """

    def __init__(
        self,
        scaler: InputScaler,
        candidates: np.ndarray,
        *,
        relearn_every: int = 5,
        min_learn_points: int = 3,
        seed: int = 0,
        n_restarts: int = 0,
        backend: Backend = IncrementalGp,
        kernel: str = "rbf",
        length_floor: np.ndarray | None = None,
        warm_start: bool = False,
        noise_max: float | None = None,
        noise_refit: float | None = None,
        extra_start: str | None = None,
    ) -> None:
        if extra_start is not None and extra_start not in EXTRA_STARTS:
            raise ValueError(
                f"unknown extra_start {extra_start!r}; expected one of {EXTRA_STARTS} or None"
            )
        self._extra_start = extra_start
        if kernel not in HARDNESS_KERNELS:
            raise ValueError(
                f"unknown hardness kernel {kernel!r}; expected one of {HARDNESS_KERNELS}"
            )
        if relearn_every < 1:
            raise ValueError(f"relearn_every must be >= 1, got {relearn_every}")
        if min_learn_points < 2:
            raise ValueError(f"min_learn_points must be >= 2, got {min_learn_points}")
        self.scaler = scaler
        self.relearn_every = relearn_every
        self.min_learn_points = min_learn_points
        self._seed = seed
        self._n_restarts = n_restarts
        self._backend = backend
        self._candidates = scaler.xyz(candidates)
        self._kind = kernel
        self._warm_start = bool(warm_start)
        if noise_max is not None and not (np.isfinite(noise_max) and noise_max > 0.0):
            raise ValueError(f"noise_max must be > 0 (natural-log units) or None, got {noise_max}")
        self._noise_max = noise_max
        if noise_refit is not None and not (np.isfinite(noise_refit) and noise_refit > 0.0):
            raise ValueError(
                f"noise_refit must be > 0 (natural-log units) or None, got {noise_refit}"
            )
        self._noise_refit = noise_refit
        self._floor = (
            None if length_floor is None else np.asarray(length_floor, float) / scaler.extent
        )
        self._X: list[np.ndarray] = []
        self._y: list[float] = []
        self._kernels: dict[int, Kernel] = {}
        self._model: tuple[int, OutputScaler, Kernel, IncrementalGp] | None = None

    @property
    def n_train(self) -> int:
        return len(self._y)

    def add(self, point: np.ndarray, hardness: float) -> None:
        """A probe's contact point p_WC (m) and hardness (N/mm, > 0)."""
        if not (np.isfinite(hardness) and hardness > 0.0):
            raise ValueError(f"hardness must be finite and > 0 N/mm, got {hardness}")
        self._X.append(self.scaler.xyz(np.asarray(point, dtype=float).reshape(1, 3))[0])
        self._y.append(float(np.log(hardness)))

    def training_set(self) -> tuple[np.ndarray, np.ndarray]:
        """The probes: (n, 3) contact points in scaled principal-axis coordinates and (n,) ln k
        (natural-log N/mm), in probe order."""
        return np.array(self._X).reshape(-1, 3), np.array(self._y)

    def length_bounds(self, X: np.ndarray) -> np.ndarray:
        """(3, 2) :func:`length_scale_bounds` (scaled) of a GP on the (k, 3) scaled probes X."""
        return length_scale_bounds(self._candidates, X, self._floor)

    def learned_at(self) -> int | None:
        """Probe count whose fit is in force now, or None before the first fit."""
        n = self.n_train
        if n < self.min_learn_points:
            return None
        return n - (n - self.min_learn_points) % self.relearn_every

    def _kernel(self, c: int, output: OutputScaler) -> Kernel:
        if c not in self._kernels:
            kernel = self._fit(c, output, self._noise_max)
            if self._noise_refit is not None:
                noise_std = np.sqrt(split_noise(kernel)[1]) * output.scale
                if noise_std > self._noise_refit:
                    kernel = self._fit(c, output, self._noise_refit)
            self._kernels[c] = kernel
        return self._kernels[c]

    def _fit(self, c: int, output: OutputScaler, noise_max: float | None) -> Kernel:
        """The marginal-likelihood fit to the first c probes (the best of its starts), its
        white-noise std at most ``noise_max`` (ln k) when given."""
        X = np.array(self._X[:c])
        y = output.forward(np.array(self._y[:c]))
        high = 1.0 if noise_max is None else (noise_max / output.scale) ** 2
        bounds = self.length_bounds(X)
        start = hardness_kernel_init(bounds, self._kind, high)
        starts = [start]
        previous = c - self.relearn_every
        if self._warm_start and previous >= self.min_learn_points:
            earlier = self._kernel(previous, self._output(previous))
            theta = np.clip(earlier.theta, *start.bounds.T)
            starts.append(start.clone_with_theta(theta))
        if self._extra_start is not None:
            starts.append(hardness_kernel_init(bounds, self._kind, high, self._extra_start))
        fits = [
            learn_kernel(
                X,
                y,
                k,
                max_points=c,
                seed=self._seed,
                n_restarts=self._n_restarts,
                return_likelihood=True,
            )
            for k in starts
        ]
        return max(fits, key=lambda fit: fit[1])[0]

    def _output(self, c: int) -> OutputScaler:
        """The output normalisation of the first c probes: their median ln k and spread."""
        y = np.array(self._y[:c])
        spread = OutputScaler.from_values(y, min_scale=1e-6, fallback=1.0).scale
        return OutputScaler(float(np.median(y)), spread)

    def _gp(self) -> tuple[OutputScaler, IncrementalGp]:
        if self.n_train == 0:
            raise ValueError("GP2 has no hardness measurements yet")
        c = self.learned_at()
        key = self.n_train if c is None else c
        if self._model is None or self._model[0] != key:
            output = self._output(key)
            kernel = default_hardness_kernel() if c is None else self._kernel(c, output)
            gp = self._backend(
                kernel,
                np.array(self._X),
                output.forward(np.array(self._y)),
                JITTER,
                candidates=self._candidates,
            )
            self._model = (key, output, kernel, gp)
        _, output, _, gp = self._model
        for i in range(gp.n_train, self.n_train):
            gp.append(self._X[i], float(output.forward(self._y[i])))
        return output, gp

    @property
    def kernel(self) -> Kernel:
        """The kernel in force now (scaled units)."""
        self._gp()
        return self._model[2]

    def noise_var(self) -> float:
        """White-noise variance of the kernel in force, in scaled units."""
        return split_noise(self.kernel)[1]

    def noise_std(self) -> float:
        """White-noise std of the kernel in force, in ln k (natural-log units)."""
        output, _ = self._gp()
        return float(np.sqrt(self.noise_var()) * output.scale)

    def probed_range(self) -> tuple[float, float]:
        """Smallest and largest ln k probed."""
        return min(self._y), max(self._y)

    def probed_median(self) -> float:
        """Median ln k probed (the base material)."""
        return float(np.median(self._y))

    def _bounded(self, mean: np.ndarray) -> np.ndarray:
        return np.clip(mean, *self.probed_range())

    def candidate_mean_std(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Log-hardness mean (held to the probed range), predictive std and latent std at E2."""
        output, gp = self._gp()
        mean, std = gp.candidate_mean_std()
        latent = np.sqrt(np.maximum(std**2 - self.noise_var(), 0.0))
        return self._bounded(output.mean_back(mean)), output.std_back(std), output.std_back(latent)

    def covariance(
        self, rows: np.ndarray, keep: bool = True, columns: np.ndarray | None = None
    ) -> np.ndarray:
        """(len(rows), len(columns)) posterior covariance of ln k between candidates ``rows``
        and candidates ``columns`` of E2 (all of E2 when None; latent, natural-log units
        squared); ``keep=False`` leaves the engine's kept block."""
        output, gp = self._gp()
        return gp.candidate_covariance(rows, keep=keep, columns=columns) * output.scale**2

    def predict(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Log-hardness mean (held to the probed range) and predictive std at (m, 3) points."""
        output, gp = self._gp()
        mean, std = gp.predict(self.scaler.xyz(points))
        return self._bounded(output.mean_back(mean)), output.std_back(std)
