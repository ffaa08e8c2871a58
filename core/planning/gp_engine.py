"""Exact Gaussian-process posterior with fixed hyperparameters, grown one row at a time.

The planner's hot loop adds one training point per probe and rescores every candidate.
A scikit-learn refit costs O(n^3) per probe (docs/design.md §6); this engine keeps the Cholesky
factor of the training covariance in two blocks,

    L = [[L0, 0 ], [B, Lp]],   K(X, X) + diag(alpha) = L L^T,

where L0 (n0 x n0) factors the initial rows once and each appended row adds one row to B
and Lp. For a fixed candidate set C it also keeps V = L^-1 K(X, C) and the posterior mean
and variance at C. Appending a point costs:

- O(n m) when the point is candidate j (its column V[:, j] is already L^-1 k(X, p)),
- O(n0^2 + n m) otherwise (one triangular solve with L0),

and variances update by subtracting the new row of V squared. The latent covariance between
a fixed set of candidate rows R and all candidates, k(C_R, C) - V_R^T V, is computed once on
request (O(n r m)) and then kept by subtracting w_R w^T for each new row w of V (O(r m)), so
a rule that reads it every step (``ivr``) does not pay O(n r m) a step. Rows that change every
step (``hybrid_tivr``'s boundary) are computed afresh at the columns asked for only, and the
kernel block k(C_R, C_cols) of the previous such request is reused for the rows the two share
(the kernel is fixed for the engine's life): the kernel, not the product with V, is most of
that block's cost. A kernel entry is the same arithmetic on the same operands whichever rows
and columns are asked for, and so is each dot product of V_R^T V_cols up to how the BLAS
blocks it (a hybrid_tivr session's boundary scores differ from the full block's by <= 9e-16
relative, tests/test_planner_reference.py). The posterior equals
scikit-learn's ``GaussianProcessRegressor(kernel, alpha=alpha, optimizer=None,
normalize_y=False)`` fitted on the same rows: the predictive variance includes the
kernel's white-noise level, as scikit-learn's does.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import LinAlgError, cholesky, solve_triangular
from sklearn.gaussian_process.kernels import Kernel

from hardprobe.planning.kernels import JITTER

#: Rows of query points evaluated at once in :meth:`IncrementalGp.predict`.
CHUNK = 2048


def _as_points(X: np.ndarray, dim: int | None, name: str) -> np.ndarray:
    X = np.asarray(X, dtype=float)
    if X.ndim != 2 or (dim is not None and X.shape[1] != dim):
        want = f"(n, {dim})" if dim is not None else "(n, d)"
        raise ValueError(f"{name} must be a {want} array, got shape {X.shape}")
    if not np.all(np.isfinite(X)):
        raise ValueError(f"{name} contains NaN or infinite coordinates")
    return X


class IncrementalGp:
    """Zero-mean GP posterior with a fixed scikit-learn ``kernel``.

    Args:
        kernel: a fitted scikit-learn kernel (hyperparameters are not changed).
        X: (n0, d) initial training inputs; may be empty.
        y: (n0,) initial training outputs.
        alpha: variance added to each initial row's diagonal (scalar or (n0,)), as
            scikit-learn's ``alpha``.
        candidates: (m, d) points whose posterior is kept up to date, or None.
    """

    def __init__(
        self,
        kernel: Kernel,
        X: np.ndarray,
        y: np.ndarray,
        alpha: float | np.ndarray = JITTER,
        candidates: np.ndarray | None = None,
    ) -> None:
        X = _as_points(X, None, "X")
        y = np.asarray(y, dtype=float).reshape(-1)
        if y.shape[0] != X.shape[0]:
            raise ValueError(f"X has {X.shape[0]} rows but y has {y.shape[0]}")
        if not np.all(np.isfinite(y)):
            raise ValueError("y contains NaN or infinite values")
        alpha = np.broadcast_to(np.asarray(alpha, dtype=float), (X.shape[0],))
        self.kernel = kernel
        self.dim = X.shape[1]
        self._X0 = X
        self._L0 = self._factor(X, alpha)
        self._beta0 = self._solve0(y)
        self._q = 0
        self._cap = 0
        self._B = np.zeros((0, X.shape[0]))
        self._Lp = np.zeros((0, 0))
        self._Xp = np.zeros((0, self.dim))
        self._bp = np.zeros(0)
        self._alpha_vec: np.ndarray | None = None
        self._C: np.ndarray | None = None
        self._cov_rows: np.ndarray | None = None
        self._cov: np.ndarray | None = None
        self._kernel_rows: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        if candidates is not None:
            self._track(_as_points(candidates, self.dim, "candidates"))

    @property
    def n_train(self) -> int:
        """Number of training rows (initial plus appended)."""
        return self._X0.shape[0] + self._q

    @property
    def n_candidates(self) -> int:
        return 0 if self._C is None else self._C.shape[0]

    def _factor(self, X: np.ndarray, alpha: np.ndarray) -> np.ndarray:
        if X.shape[0] == 0:
            return np.zeros((0, 0))
        K = self.kernel(X)
        K[np.diag_indices_from(K)] += alpha
        try:
            return cholesky(K, lower=True, overwrite_a=True, check_finite=False)
        except LinAlgError:
            raise ValueError(
                "training covariance is not positive definite; duplicate points need a "
                "white-noise term or alpha > 0"
            ) from None

    def _solve0(self, rhs: np.ndarray) -> np.ndarray:
        if self._L0.shape[0] == 0:
            return np.zeros((0,) + rhs.shape[1:])
        return solve_triangular(self._L0, rhs, lower=True, check_finite=False)

    def _solve_appended(self, v0: np.ndarray, k_p: np.ndarray) -> np.ndarray:
        """Lp^-1 (k_p - B v0): the appended block of L^-1 k for a (q,) or (q, c) right side."""
        if self._q == 0:
            return np.zeros((0,) + k_p.shape[1:])
        rhs = k_p - self._B[: self._q] @ v0
        return solve_triangular(self._Lp[: self._q, : self._q], rhs, lower=True, check_finite=False)

    def _track(self, C: np.ndarray) -> None:
        self._C = C
        self._kernel_rows = None
        self._V0 = self._solve0(self.kernel(self._X0, C))
        self._W = np.zeros((self._cap, C.shape[0]))
        self._cand_var = self.kernel.diag(C) - np.einsum("ij,ij->j", self._V0, self._V0)
        self._cand_mean = self._V0.T @ self._beta0

    def release_candidates(self) -> None:
        """Stop tracking the candidate set (frees its n x m block)."""
        self._C = None
        self._V0 = self._W = self._cand_var = self._cand_mean = None
        self._cov_rows = self._cov = self._kernel_rows = None

    def _grow(self) -> None:
        cap = max(16, 2 * self._cap)
        n0, q = self._X0.shape[0], self._q

        def grown(old: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
            new = np.zeros(shape)
            new[tuple(slice(0, s) for s in old.shape)] = old
            return new

        self._B = grown(self._B[:q], (cap, n0))
        self._Lp = grown(self._Lp[:q, :q], (cap, cap))
        self._Xp = grown(self._Xp[:q], (cap, self.dim))
        self._bp = grown(self._bp[:q], (cap,))
        if self._C is not None:
            self._W = grown(self._W[:q], (cap, self._C.shape[0]))
        self._cap = cap

    def append(self, x: np.ndarray, y: float, alpha: float = JITTER) -> None:
        """Add the training row (x, y) with diagonal variance ``alpha`` added."""
        x = _as_points(np.reshape(x, (1, -1)), self.dim, "x")
        v0 = self._solve0(self.kernel(self._X0, x)[:, 0])
        vp = self._solve_appended(v0, self.kernel(self._Xp[: self._q], x)[:, 0])
        self._push(x[0], float(y), float(alpha), v0, vp)

    def append_candidate(self, j: int, y: float, alpha: float = JITTER) -> None:
        """Add the training row (candidates[j], y), reusing the tracked column of V."""
        if self._C is None:
            raise ValueError("no candidate set is tracked")
        if not 0 <= j < self._C.shape[0]:
            raise ValueError(f"candidate index {j} out of range 0..{self._C.shape[0] - 1}")
        self._push(self._C[j], float(y), float(alpha), self._V0[:, j], self._W[: self._q, j])

    def _push(self, x: np.ndarray, y: float, alpha: float, v0: np.ndarray, vp: np.ndarray) -> None:
        if not np.isfinite(y):
            raise ValueError(f"training output must be finite, got {y}")
        if not alpha >= 0.0:
            raise ValueError(f"alpha must be >= 0, got {alpha}")
        prior = float(self.kernel.diag(x[None])[0]) + alpha
        d2 = prior - float(v0 @ v0) - float(vp @ vp)
        if not d2 > 1e-12 * prior:
            raise ValueError(
                "new training point makes the covariance singular (a duplicate with no noise)"
            )
        if self._q == self._cap:
            self._grow()
        q, d = self._q, np.sqrt(d2)
        b = (y - float(v0 @ self._beta0) - float(vp @ self._bp[:q])) / d
        self._B[q] = v0
        self._Lp[q, :q] = vp
        self._Lp[q, q] = d
        self._Xp[q] = x
        self._bp[q] = b
        if self._C is not None:
            k_c = self.kernel(x[None], self._C)[0]
            w = (k_c - v0 @ self._V0 - vp @ self._W[:q]) / d
            self._W[q] = w
            self._cand_var -= w * w
            self._cand_mean += w * b
            if self._cov is not None:
                self._cov -= np.outer(w[self._cov_rows], w)
        self._q = q + 1
        self._alpha_vec = None

    def candidate_mean_std(self) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and predictive std (incl. white noise) at the tracked candidates."""
        if self._C is None:
            raise ValueError("no candidate set is tracked")
        return self._cand_mean.copy(), np.sqrt(np.maximum(self._cand_var, 0.0))

    def candidate_covariance(
        self, rows: np.ndarray, keep: bool = True, columns: np.ndarray | None = None
    ) -> np.ndarray:
        """(len(rows), len(columns)) latent posterior covariance between candidates ``rows`` and
        candidates ``columns`` (all tracked candidates when None); the white noise is not in
        it: k(C_r, C_c) - V_r^T V_c.

        With ``keep`` the block of all columns is kept for the last set of rows and updated on
        every append (O(r m)), so asking again for the same rows costs a copy; a new set costs
        O(n r m). Without it (rows that change every step) the kept block is left as it is and
        only the asked columns are computed, O(n r c), with the kernel evaluated only for the
        rows the previous ``keep=False`` block lacks (:meth:`_kernel_block`)."""
        if self._C is None:
            raise ValueError("no candidate set is tracked")
        rows = np.asarray(rows, dtype=int)
        cols = slice(None) if columns is None else np.asarray(columns, dtype=int)
        if self._cov is not None and np.array_equal(rows, self._cov_rows):
            return self._cov[:, cols].copy()
        if keep or columns is None:
            V = np.concatenate([self._V0, self._W[: self._q]])
        if keep:
            cov = self.kernel(self._C[rows], self._C) - V[:, rows].T @ V
            self._cov, self._cov_rows = cov, rows.copy()
            return cov[:, cols].copy()
        if columns is None:
            return self._kernel_block(rows, np.arange(self._C.shape[0])) - V[:, rows].T @ V
        return self._kernel_block(rows, cols) - self._V_at(rows).T @ self._V_at(cols)

    def _V_at(self, index: np.ndarray) -> np.ndarray:
        """(n, len(index)) columns ``index`` of V = L^-1 K(X, C), without copying all of V."""
        return np.concatenate([self._V0[:, index], self._W[: self._q, index]])

    def _positions(self, index: np.ndarray) -> np.ndarray:
        """(m,) position of each candidate in ``index``, -1 where it is not in it."""
        at = np.full(self._C.shape[0], -1)
        at[index] = np.arange(index.size)
        return at

    def _kernel_block(self, rows: np.ndarray, columns: np.ndarray) -> np.ndarray:
        """k(C_rows, C_columns) (scaled units), copying the rows the previous call's block has
        when its columns include these and evaluating the kernel for the others only."""
        K = np.empty((rows.size, columns.size))
        missing = np.ones(rows.size, dtype=bool)
        if self._kernel_rows is not None:
            old_rows, old_columns, old = self._kernel_rows
            column_at = self._positions(old_columns)[columns]
            if np.all(column_at >= 0):
                row_at = self._positions(old_rows)[rows]
                missing = row_at < 0
                K[~missing] = old[np.ix_(row_at[~missing], column_at)]
        if np.any(missing):
            K[missing] = self.kernel(self._C[rows[missing]], self._C[columns])
        self._kernel_rows = (rows.copy(), columns.copy(), K)
        return K

    def _weights(self) -> np.ndarray:
        """K^-1 y for all training rows (cached until the next append)."""
        if self._alpha_vec is None:
            q = self._q
            a_p = (
                solve_triangular(self._Lp[:q, :q], self._bp[:q], lower=True, trans="T")
                if q
                else np.zeros(0)
            )
            rhs0 = self._beta0 - self._B[:q].T @ a_p
            a_0 = (
                solve_triangular(self._L0, rhs0, lower=True, trans="T")
                if self._L0.shape[0]
                else np.zeros(0)
            )
            self._alpha_vec = np.concatenate([a_0, a_p])
        return self._alpha_vec

    def predict(
        self, Xq: np.ndarray, return_std: bool = True
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Posterior mean and (optionally) predictive std at (m, d) query points.

        The mean costs O(n m); the std O(n0^2 m), evaluated in chunks of ``CHUNK`` rows.
        """
        Xq = _as_points(Xq, self.dim, "query points")
        X = np.concatenate([self._X0, self._Xp[: self._q]])
        if not return_std:
            if X.shape[0] == 0:
                return np.zeros(Xq.shape[0]), None
            return self.kernel(Xq, X) @ self._weights(), None
        mean = np.empty(Xq.shape[0])
        var = np.empty(Xq.shape[0])
        for start in range(0, Xq.shape[0], CHUNK):
            Q = Xq[start : start + CHUNK]
            V0 = self._solve0(self.kernel(self._X0, Q))
            Vp = self._solve_appended(V0, self.kernel(self._Xp[: self._q], Q))
            mean[start : start + Q.shape[0]] = V0.T @ self._beta0 + Vp.T @ self._bp[: self._q]
            var[start : start + Q.shape[0]] = (
                self.kernel.diag(Q) - np.einsum("ij,ij->j", V0, V0) - np.einsum("ij,ij->j", Vp, Vp)
            )
        return mean, np.sqrt(np.maximum(var, 0.0))
