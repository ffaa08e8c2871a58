"""The plain scikit-learn path: the reference the fast engine is tested against.

:class:`SklearnGp` has the interface of :class:`hardprobe.planning.gp_engine.IncrementalGp`
but refits ``GaussianProcessRegressor(kernel, alpha, optimizer=None)`` on all rows whenever
it is queried after a change, exactly what a literal implementation of Algorithm 1 does
each iteration. It is slow by design (docs/design.md §6) and exists to check the fast engine and
to time it in ``benchmarks/planner_speed.py``.
"""

from __future__ import annotations

import numpy as np
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import Kernel

from hardprobe.planning.kernels import JITTER


class SklearnGp:
    """Reference GP posterior: a scikit-learn refit with fixed hyperparameters per query."""

    def __init__(
        self,
        kernel: Kernel,
        X: np.ndarray,
        y: np.ndarray,
        alpha: float | np.ndarray = JITTER,
        candidates: np.ndarray | None = None,
    ) -> None:
        X = np.asarray(X, dtype=float)
        if X.ndim != 2:
            raise ValueError(f"X must be an (n, d) array, got shape {X.shape}")
        self.kernel = kernel
        self.dim = X.shape[1]
        self._X = list(X)
        self._y = list(np.asarray(y, dtype=float).reshape(-1))
        self._alpha = list(np.broadcast_to(np.asarray(alpha, dtype=float), (X.shape[0],)))
        self._C = None if candidates is None else np.asarray(candidates, dtype=float)
        self._gpr: GaussianProcessRegressor | None = None

    @property
    def n_train(self) -> int:
        return len(self._X)

    @property
    def n_candidates(self) -> int:
        return 0 if self._C is None else self._C.shape[0]

    def release_candidates(self) -> None:
        self._C = None

    def append(self, x: np.ndarray, y: float, alpha: float = JITTER) -> None:
        self._X.append(np.asarray(x, dtype=float).reshape(self.dim))
        self._y.append(float(y))
        self._alpha.append(float(alpha))
        self._gpr = None

    def append_candidate(self, j: int, y: float, alpha: float = JITTER) -> None:
        if self._C is None:
            raise ValueError("no candidate set is tracked")
        self.append(self._C[j], y, alpha)

    def _fitted(self) -> GaussianProcessRegressor | None:
        if self._gpr is None and self._X:
            self._gpr = GaussianProcessRegressor(
                kernel=self.kernel, alpha=np.array(self._alpha), optimizer=None, normalize_y=False
            ).fit(np.array(self._X), np.array(self._y))
        return self._gpr

    def candidate_mean_std(self) -> tuple[np.ndarray, np.ndarray]:
        if self._C is None:
            raise ValueError("no candidate set is tracked")
        mean, std = self.predict(self._C)
        return mean, std

    def candidate_covariance(
        self, rows: np.ndarray, keep: bool = True, columns: np.ndarray | None = None
    ) -> np.ndarray:
        """(len(rows), len(columns)) latent posterior covariance between candidates ``rows``
        and candidates ``columns`` (all tracked candidates when None), from the full posterior
        covariance of the refit (``keep`` is the fast engine's caching flag; nothing is kept
        here)."""
        if self._C is None:
            raise ValueError("no candidate set is tracked")
        rows = np.asarray(rows, dtype=int)
        C = self._C if columns is None else self._C[np.asarray(columns, dtype=int)]
        prior = self.kernel(self._C[rows], C)
        if not self._X:
            return prior
        X = np.array(self._X)
        K = self.kernel(X) + np.diag(self._alpha)
        return prior - self.kernel(self._C[rows], X) @ np.linalg.solve(K, self.kernel(X, C))

    def predict(
        self, Xq: np.ndarray, return_std: bool = True
    ) -> tuple[np.ndarray, np.ndarray | None]:
        Xq = np.asarray(Xq, dtype=float)
        gpr = self._fitted()
        if gpr is None:
            std = np.sqrt(self.kernel.diag(Xq)) if return_std else None
            return np.zeros(Xq.shape[0]), std
        if return_std:
            return gpr.predict(Xq, return_std=True)
        return gpr.predict(Xq), None
