"""The planner on the fast engine equals the planner on plain scikit-learn refits."""

import numpy as np
import pytest

from hardprobe.planning import TwoLayerGpPlanner
from hardprobe.planning.synthetic import SyntheticSteak, run_session

RTOL = 1e-6
OPTIONS = dict(max_kernel_points=200, direction_options={"facet_tolerance": 0.006})


@pytest.fixture(scope="module", params=["paper", "straddle", "hybrid", "hybrid_ivr"])
def sessions(request):
    """One catalogue-like steak (12 x 8 x 3 cm, noisy), planned with both engines: with the
    paper's rule, the straddle rule (which also reads GP2's held mean), the default hybrid and
    hybrid_ivr (which also reads GP2's posterior covariance)."""
    steak = SyntheticSteak()
    cloud = steak.sample(400, seed=11)
    planners, targets = {}, {}
    for engine in ("fast", "sklearn"):
        planners[engine] = TwoLayerGpPlanner(
            cloud, num1=6, num2=10, strategy=request.param, seed=4, engine=engine, **OPTIONS
        )
        targets[engine] = run_session(planners[engine], steak, seed=4)
    return steak, planners, targets


def _assert_close(actual, expected):
    np.testing.assert_allclose(actual, expected, rtol=RTOL, atol=RTOL * np.abs(expected).max())


def _assert_same_targets(fast, reference, atol):
    """Same index, phase, direction and candidate; points equal to ``atol`` (m) and RTOL (or
    exactly with ``atol=0``)."""
    for a, b in zip(fast, reference, strict=True):
        key = (a.index, a.phase, a.direction, a.cloud_index)
        assert key == (b.index, b.phase, b.direction, b.cloud_index)
        np.testing.assert_allclose(a.point, b.point, rtol=RTOL if atol else 0.0, atol=atol)


def test_both_engines_choose_the_same_targets(sessions):
    _, _, targets = sessions
    fast, reference = targets["fast"], targets["sklearn"]
    assert len(fast) == len(reference) == 16
    _assert_same_targets(fast, reference, atol=1e-9)
    assert {t.phase for t in fast} == {1, 2}


def test_both_engines_predict_the_same_height_and_hardness(sessions):
    steak, planners, _ = sessions
    rng = np.random.default_rng(0)
    xy = rng.uniform([-0.07, -0.05], [0.07, 0.05], (200, 2))
    for got, want in zip(
        planners["fast"].predict_height(xy), planners["sklearn"].predict_height(xy), strict=True
    ):
        _assert_close(got, want)
    points = steak.sample(300, noise=0.0, seed=1)
    for got, want in zip(
        planners["fast"].predict_hardness(points),
        planners["sklearn"].predict_hardness(points),
        strict=True,
    ):
        _assert_close(got, want)
    fast_map, ref_map = planners["fast"].hardness_map(), planners["sklearn"].hardness_map()
    _assert_close(fast_map.points, ref_map.points)
    _assert_close(fast_map.hardness, ref_map.hardness)
    _assert_close(fast_map.hardness_std, ref_map.hardness_std)


def _full_block_covariance(self, rows, keep=True, columns=None):
    """``IncrementalGp.candidate_covariance`` before the boundary fast path (main at f81e593):
    the block of all candidates computed afresh, then the asked columns (the planner took its
    E1 columns from it in phase 1)."""
    rows = np.asarray(rows, dtype=int)
    if self._cov is not None and np.array_equal(rows, self._cov_rows):
        cov = self._cov.copy()
    else:
        V = np.concatenate([self._V0, self._W[: self._q]])
        cov = self.kernel(self._C[rows], self._C) - V[:, rows].T @ V
        if keep:
            self._cov, self._cov_rows = cov, rows.copy()
            cov = cov.copy()
    return cov if columns is None else cov[:, columns]


def _all_candidates_boundary_score(posterior, level, eligible=None):
    """``strategies.boundary_score`` before the fast path: every candidate scored."""
    from scipy.special import ndtr

    from hardprobe.planning.strategies import BOUNDARY_POINTS, variance_reduction

    mu = posterior.mean if posterior.cloud_mean is None else posterior.cloud_mean
    s = posterior.std if posterior.cloud_std is None else posterior.cloud_std
    wrong = ndtr(-np.abs(mu - level) / np.maximum(s, 1e-12))
    rows = np.sort(np.argsort(-wrong, kind="stable")[:BOUNDARY_POINTS])
    cov = posterior.covariance(rows, keep=False)
    return variance_reduction(cov, posterior.std, wrong[rows])


def test_hybrid_tivr_fast_boundary_turns_choose_what_the_full_blocks_choose(monkeypatch):
    """hybrid_tivr's boundary turns score only the eligible candidates and reuse kernel rows
    between turns; a session (1,500-point steak, 10 + 30 probes, boundary turns in both
    phases) takes the same targets to the last digit as with the full blocks of every
    candidate (the reference above), and every boundary score at an eligible candidate equals
    the reference's to 1e-12 (each entry is the same arithmetic on the same operands; only the
    BLAS product's blocking could round differently)."""
    from hardprobe.planning import strategies
    from hardprobe.planning.gp_engine import IncrementalGp

    steak = SyntheticSteak()
    cloud = steak.sample(1500, seed=3)
    fast_block = IncrementalGp._kernel_block
    scores, targets, reused = {}, {}, []

    def counted_block(self, rows, columns):
        if self._kernel_rows is not None and np.all(np.isin(columns, self._kernel_rows[1])):
            reused.append(int(np.count_nonzero(np.isin(rows, self._kernel_rows[0]))))
        return fast_block(self, rows, columns)

    for path in ("fast", "reference"):
        if path == "reference":
            monkeypatch.setattr(IncrementalGp, "candidate_covariance", _full_block_covariance)
            score = _all_candidates_boundary_score
        else:
            monkeypatch.setattr(IncrementalGp, "_kernel_block", counted_block)
            score = strategies.boundary_score
        scores[path] = []

        def recorded(posterior, level, eligible=None, score=score, out=scores[path]):
            result = score(posterior, level, eligible)
            out.append((posterior.cloud_mean is not None, eligible.copy(), result))
            return result

        monkeypatch.setattr(strategies, "boundary_score", recorded)
        planner = TwoLayerGpPlanner(
            cloud, num1=10, num2=30, strategy="hybrid_tivr", seed=2, **OPTIONS
        )
        targets[path] = run_session(planner, steak, seed=2)
    fast, reference = targets["fast"], targets["reference"]
    assert len(fast) == len(reference) == 40
    _assert_same_targets(fast, reference, atol=0.0)
    assert len(scores["fast"]) == len(scores["reference"]) >= 10
    assert {phase1 for phase1, *_ in scores["fast"]} == {True, False}
    for (_, eligible, got), (_, same, want) in zip(
        scores["fast"], scores["reference"], strict=True
    ):
        assert np.array_equal(eligible, same)
        np.testing.assert_allclose(got[eligible], want[eligible], rtol=1e-12, atol=0.0)
        assert np.all(got[~eligible] == -np.inf)
    assert sum(reused) > 0
