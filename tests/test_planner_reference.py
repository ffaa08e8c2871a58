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


def test_both_engines_choose_the_same_targets(sessions):
    _, _, targets = sessions
    fast, reference = targets["fast"], targets["sklearn"]
    assert len(fast) == len(reference) == 16
    for a, b in zip(fast, reference, strict=True):
        assert (a.index, a.phase, a.direction, a.cloud_index) == (
            b.index,
            b.phase,
            b.direction,
            b.cloud_index,
        )
        np.testing.assert_allclose(a.point, b.point, rtol=RTOL, atol=1e-9)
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
