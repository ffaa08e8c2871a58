"""The incremental GP engine equals scikit-learn's GaussianProcessRegressor (fixed kernel)."""

import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, Matern, WhiteKernel

from hardprobe.planning.gp_engine import IncrementalGp
from hardprobe.planning.gp_reference import SklearnGp
from hardprobe.planning.kernels import initial_kernel, learn_kernel, split_noise, with_noise

RTOL = 1e-6


def _fitted_kernel(rng, dim):
    X = rng.uniform(-0.5, 0.5, (150, dim))
    y = np.sin(4 * X[:, 0]) + 0.1 * rng.normal(size=150)
    return learn_kernel(X, y, initial_kernel(), max_points=150)


def _assert_close(actual, expected):
    np.testing.assert_allclose(actual, expected, rtol=RTOL, atol=RTOL * np.abs(expected).max())


@pytest.mark.parametrize("dim", [2, 3])
def test_incremental_posterior_equals_sklearn_refit(dim):
    rng = np.random.default_rng(dim)
    kernel = _fitted_kernel(rng, dim)
    X = rng.uniform(-0.5, 0.5, (200, dim))
    y = rng.normal(size=200)
    alpha = rng.uniform(1e-4, 1e-2, 200)
    C = rng.uniform(-0.5, 0.5, (120, dim))
    engine = IncrementalGp(kernel, X, y, alpha, candidates=C)
    rows_X, rows_y, rows_a = [X], [y], [alpha]
    for i in range(40):
        y_new, a_new = rng.normal(), 10.0 ** rng.uniform(-8, -3)
        if i % 2:
            j = int(rng.integers(C.shape[0]))
            engine.append_candidate(j, y_new, a_new)
            rows_X.append(C[j : j + 1])
        else:
            x = rng.uniform(-0.6, 0.6, dim)
            engine.append(x, y_new, a_new)
            rows_X.append(x[None])
        rows_y.append([y_new])
        rows_a.append([a_new])
    gpr = GaussianProcessRegressor(kernel, alpha=np.concatenate(rows_a), optimizer=None).fit(
        np.concatenate(rows_X), np.concatenate(rows_y)
    )
    assert engine.n_train == 240
    mean, std = engine.candidate_mean_std()
    ref_mean, ref_std = gpr.predict(C, return_std=True)
    _assert_close(mean, ref_mean)
    _assert_close(std, ref_std)
    Q = rng.uniform(-0.7, 0.7, (300, dim))
    q_mean, q_std = engine.predict(Q)
    ref_mean, ref_std = gpr.predict(Q, return_std=True)
    _assert_close(q_mean, ref_mean)
    _assert_close(q_std, ref_std)
    _assert_close(engine.predict(Q, return_std=False)[0], ref_mean)


def test_engine_starts_empty_and_matches_the_reference_backend():
    rng = np.random.default_rng(7)
    kernel = ConstantKernel(0.8) * RBF(0.3) + WhiteKernel(0.01)
    C = rng.uniform(-0.5, 0.5, (50, 3))
    engine = IncrementalGp(kernel, np.zeros((0, 3)), np.zeros(0), candidates=C)
    reference = SklearnGp(kernel, np.zeros((0, 3)), np.zeros(0), candidates=C)
    _assert_close(engine.candidate_mean_std()[1], np.sqrt(kernel.diag(C)))
    for _ in range(12):
        x, y = rng.uniform(-0.5, 0.5, 3), rng.normal()
        engine.append(x, y)
        reference.append(x, y)
    for got, want in zip(engine.candidate_mean_std(), reference.candidate_mean_std(), strict=True):
        _assert_close(got, want)


def test_adding_a_training_point_never_raises_the_candidate_std():
    rng = np.random.default_rng(3)
    kernel = ConstantKernel(1.0) * RBF(0.2) + WhiteKernel(0.05)
    C = rng.uniform(-0.5, 0.5, (80, 2))
    engine = IncrementalGp(
        kernel, rng.uniform(-0.5, 0.5, (30, 2)), rng.normal(size=30), candidates=C
    )
    before = engine.candidate_mean_std()[1]
    engine.append_candidate(5, 0.3)
    after = engine.candidate_mean_std()[1]
    assert np.all(after <= before + 1e-12)
    assert after[5] < before[5]


def test_bad_input_is_rejected_with_clear_errors():
    kernel = ConstantKernel(1.0) * RBF(0.2)
    X = np.array([[0.0, 0.0], [0.1, 0.0]])
    with pytest.raises(ValueError, match="NaN"):
        IncrementalGp(kernel, np.array([[0.0, np.nan]]), np.zeros(1))
    with pytest.raises(ValueError, match="rows"):
        IncrementalGp(kernel, X, np.zeros(3))
    with pytest.raises(ValueError, match="positive definite"):
        IncrementalGp(kernel, np.vstack([X, X[:1]]), np.zeros(3), alpha=0.0)
    engine = IncrementalGp(kernel, X, np.zeros(2), alpha=0.0, candidates=X)
    with pytest.raises(ValueError, match="singular"):
        engine.append(X[0], 1.0, alpha=0.0)
    with pytest.raises(ValueError, match="out of range"):
        engine.append_candidate(2, 1.0)
    with pytest.raises(ValueError, match="finite"):
        engine.append(np.array([0.3, 0.3]), np.nan)
    engine.append(np.array([0.3, 0.3]), 1.0)
    assert engine.n_train == 3


def test_noise_split_and_fixed_noise_kernel():
    kernel = ConstantKernel(2.0) * RBF(0.4) + WhiteKernel(0.03)
    signal, noise = split_noise(kernel)
    assert noise == pytest.approx(0.03)
    rebuilt = with_noise(signal, 1e-4)
    X = np.array([[0.0, 0.0], [0.2, 0.1]])
    np.testing.assert_allclose(rebuilt(X) - signal(X), 1e-4 * np.eye(2))
    with pytest.raises(ValueError, match="WhiteKernel"):
        split_noise(signal)


def test_candidate_covariance_equals_sklearn_posterior_covariance():
    """The latent covariance the ivr rule uses: the engine's (with appended rows) and the
    reference backend's both equal scikit-learn's posterior covariance minus the white noise."""
    rng = np.random.default_rng(5)
    kernel = ConstantKernel(0.8) * RBF([0.2, 0.4, 0.3]) + WhiteKernel(0.05)
    X = rng.uniform(-0.5, 0.5, (12, 3))
    y = rng.normal(size=12)
    C = rng.uniform(-0.5, 0.5, (60, 3))
    engine = IncrementalGp(kernel, X[:0], y[:0], candidates=C)
    reference = SklearnGp(kernel, X[:0], y[:0], candidates=C)
    for x, v in zip(X, y, strict=True):
        engine.append(x, v)
        reference.append(x, v)
    rows = np.array([0, 7, 59])
    gpr = GaussianProcessRegressor(kernel, alpha=1e-10, optimizer=None).fit(X, y)
    _, cov = gpr.predict(C, return_cov=True)
    expected = cov[rows] - 0.05 * np.eye(60)[rows]
    _assert_close(engine.candidate_covariance(rows), expected)
    _assert_close(reference.candidate_covariance(rows), expected)


def test_candidate_covariance_is_kept_up_to_date_across_appends():
    """The block asked for once is updated on every append (candidate and off-candidate rows),
    and after each equals the scikit-learn posterior covariance of the rows so far; asking for
    other rows gives theirs, and the returned block is a copy the caller may change."""
    rng = np.random.default_rng(8)
    kernel = ConstantKernel(0.6) * RBF([0.3, 0.2, 0.5]) + WhiteKernel(0.02)
    C = rng.uniform(-0.5, 0.5, (50, 3))
    X0 = rng.uniform(-0.5, 0.5, (4, 3))
    y0 = rng.normal(size=4)
    engine = IncrementalGp(kernel, X0, y0, candidates=C)
    rows = np.array([3, 10, 42])
    X, y = list(X0), list(y0)
    engine.candidate_covariance(rows)[:] = 1e9
    for step in range(6):
        v = float(rng.normal())
        if step % 2:
            x = rng.uniform(-0.5, 0.5, 3)
            engine.append(x, v)
        else:
            x = C[5 * step + 1]
            engine.append_candidate(5 * step + 1, v)
        X.append(x)
        y.append(v)
        gpr = GaussianProcessRegressor(kernel, alpha=1e-10, optimizer=None).fit(np.array(X), y)
        _, cov = gpr.predict(C, return_cov=True)
        _assert_close(engine.candidate_covariance(rows), cov[rows] - 0.02 * np.eye(50)[rows])
    other = np.array([0, 49])
    _assert_close(engine.candidate_covariance(other), cov[other] - 0.02 * np.eye(50)[other])


def test_candidate_covariance_without_keep_leaves_the_kept_block():
    """``keep=False`` (hybrid_tivr's boundary rows, new every step) gives those rows' covariance
    and leaves the kept block of the integration rows in place and up to date."""
    rng = np.random.default_rng(9)
    kernel = ConstantKernel(0.6) * RBF([0.3, 0.2, 0.5]) + WhiteKernel(0.02)
    C = rng.uniform(-0.5, 0.5, (40, 3))
    X = list(rng.uniform(-0.5, 0.5, (5, 3)))
    y = list(rng.normal(size=5))
    engine = IncrementalGp(kernel, np.array(X), np.array(y), candidates=C)
    kept, other = np.array([1, 2, 30]), np.array([0, 5, 39])
    engine.candidate_covariance(kept)
    for step in range(3):
        gpr = GaussianProcessRegressor(kernel, alpha=1e-10, optimizer=None).fit(np.array(X), y)
        cov = gpr.predict(C, return_cov=True)[1] - 0.02 * np.eye(40)
        _assert_close(engine.candidate_covariance(other, keep=False), cov[other])
        assert np.array_equal(engine._cov_rows, kept)
        _assert_close(engine.candidate_covariance(kept), cov[kept])
        X.append(C[step])
        y.append(float(rng.normal()))
        engine.append_candidate(step, y[-1])


@pytest.mark.parametrize("matern", [False, True])
def test_boundary_blocks_at_some_columns_reuse_kernel_rows_and_equal_the_full_block(matern):
    """``keep=False`` with ``columns`` (hybrid_tivr's boundary rows, at the eligible
    candidates): over appends, with row sets that share some rows with the previous one and
    columns that shrink (kernel rows reused), grow (not reused) or are all, each block equals
    the full block of the rows at those columns (the slow path, k(C_r, C) - V_r^T V from the
    engine's V) to 1e-12 and scikit-learn's posterior covariance to RTOL; the reference
    backend gives the same block."""
    rng = np.random.default_rng(12)
    base = Matern([0.3, 0.2, 0.5], nu=2.5) if matern else RBF([0.3, 0.2, 0.5])
    kernel = ConstantKernel(0.6) * base + WhiteKernel(0.02)
    m = 80
    C = rng.uniform(-0.5, 0.5, (m, 3))
    X, y = list(rng.uniform(-0.5, 0.5, (5, 3))), list(rng.normal(size=5))
    engine = IncrementalGp(kernel, np.array(X), np.array(y), candidates=C)
    reference = SklearnGp(kernel, np.array(X), np.array(y), candidates=C)
    engine.candidate_covariance(np.array([1, 2, 30]))
    rows = np.sort(rng.choice(m, 12, replace=False))
    columns = np.arange(m)
    reused = 0
    for step in range(8):
        keep_rows = rows[rng.random(rows.size) < 0.7]
        rows = np.union1d(keep_rows, rng.choice(m, 12 - keep_rows.size, replace=False))
        if step % 3 == 2:
            columns = np.sort(rng.choice(m, 60, replace=False))
        else:
            columns = columns[rng.random(columns.size) < 0.9]
        cached = engine._kernel_rows
        if cached is not None and np.all(np.isin(columns, cached[1])):
            reused += int(np.count_nonzero(np.isin(rows, cached[0])))
        block = engine.candidate_covariance(rows, keep=False, columns=columns)
        V = np.concatenate([engine._V0, engine._W[: engine._q]])
        full = kernel(C[rows], C) - V[:, rows].T @ V
        np.testing.assert_allclose(block, full[:, columns], rtol=1e-12, atol=1e-12)
        gpr = GaussianProcessRegressor(kernel, alpha=1e-10, optimizer=None).fit(np.array(X), y)
        cov = gpr.predict(C, return_cov=True)[1] - 0.02 * np.eye(m)
        _assert_close(block, cov[np.ix_(rows, columns)])
        _assert_close(reference.candidate_covariance(rows, keep=False, columns=columns), block)
        np.testing.assert_allclose(
            engine.candidate_covariance(rows, keep=False), full, rtol=1e-12, atol=1e-12
        )
        assert np.array_equal(engine._cov_rows, [1, 2, 30])
        j = int(rng.integers(m))
        X.append(C[j])
        y.append(float(rng.normal()))
        engine.append_candidate(j, y[-1])
        reference.append_candidate(j, y[-1])
    assert reused > 10
