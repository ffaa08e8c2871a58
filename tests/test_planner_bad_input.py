"""Bad clouds, bad options and bad measurements: clear errors or documented skips."""

import warnings

import numpy as np
import pytest

from hardprobe.planning import STRATEGIES, TwoLayerGpPlanner
from hardprobe.planning.synthetic import SyntheticSteak, run_session
from hardprobe.probing.records import ProbeResult

OPTIONS = dict(max_kernel_points=200, direction_options={"facet_tolerance": 0.006})
STEAK = SyntheticSteak()
CLOUD = STEAK.sample(400, seed=31)


@pytest.fixture(scope="module")
def kernel():
    return TwoLayerGpPlanner(CLOUD, num1=1, num2=0, **OPTIONS).height_kernel


def _planner(kernel, cloud=CLOUD, **kwargs):
    return TwoLayerGpPlanner(cloud, height_kernel=kernel, **(OPTIONS | kwargs))


def test_bad_clouds_raise_clear_errors(kernel):
    with pytest.raises(ValueError, match="empty"):
        TwoLayerGpPlanner(np.zeros((0, 3)))
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        TwoLayerGpPlanner(np.zeros((10, 2)))
    bad = CLOUD.copy()
    bad[[3, 50], 1] = np.nan
    bad[7, 2] = np.inf
    with pytest.raises(ValueError, match="3 rows with NaN"):
        TwoLayerGpPlanner(bad)
    with pytest.raises(ValueError, match="top-surface points"):
        _planner(kernel, cloud=CLOUD[:2])


def test_bad_options_raise_clear_errors(kernel):
    for kwargs, message in (
        (dict(num1=-1), "num1"),
        (dict(num2=2.5), "num2"),
        (dict(num1=0, num2=0), "at least 1"),
        (dict(strategy="best"), "unknown strategy"),
        (dict(engine="gpu"), "unknown engine"),
        (dict(stop_height_std=0.0), "stop_height_std"),
        (dict(integration_points=0), "integration_points"),
        (dict(integration_points=True), "integration_points"),
        (dict(hardness_restarts=-1), "hardness_restarts"),
        (dict(hardness_length_floor=(0.0, 0.01)), "hardness_length_floor"),
        (dict(hardness_length_floor=-0.01), "hardness_length_floor"),
        (dict(hardness_inputs="surface"), "unknown hardness_inputs"),
        (dict(feature_radius=0.0), "feature_radius"),
        (dict(feature_radius=float("nan")), "feature_radius"),
        (dict(hardness_noise_max=-0.1), "noise_max"),
        (dict(directions=["z-"] * 3), "one entry per cloud point"),
        (dict(directions=["up"] * CLOUD.shape[0]), "unknown probe directions"),
    ):
        with pytest.raises(ValueError, match=message):
            _planner(kernel, **kwargs)


def test_duplicate_points_are_kept_but_never_proposed_twice(kernel):
    cloud = np.concatenate([CLOUD, CLOUD[:150]])
    with pytest.warns(UserWarning, match="150 duplicate points"):
        planner = _planner(kernel, cloud=cloud, num1=2, num2=40, strategy="random")
    targets = run_session(planner, STEAK)
    rows = [t.cloud_index for t in targets if t.phase == 2]
    assert len(rows) == 40 and all(r < CLOUD.shape[0] for r in rows)
    assert planner.hardness_map().points.shape[0] == cloud.shape[0] + 2


def test_num1_zero_starts_phase_two_at_the_centre(kernel):
    planner = _planner(kernel, num1=0, num2=6)
    targets = run_session(planner, STEAK)
    assert [t.phase for t in targets] == [2] * 6
    eligible = planner.candidate_mask(2)
    centroid = CLOUD[eligible].mean(axis=0)
    distance = np.linalg.norm(CLOUD - centroid, axis=1)
    assert targets[0].cloud_index == int(np.flatnonzero(eligible)[np.argmin(distance[eligible])])
    mean, std = planner.predict_hardness(CLOUD[:5])
    assert np.all(np.isfinite(mean)) and np.all(std > 0)


def test_all_unprobeable_points_end_phase_two_at_once(kernel):
    none = [None] * CLOUD.shape[0]
    with pytest.warns(UserWarning, match="unprobeable"):
        planner = _planner(kernel, num1=3, num2=10, directions=none)
    targets = run_session(planner, STEAK)
    assert [t.phase for t in targets] == [1, 1, 1]
    assert planner.stop_reasons == {1: "budget", 2: "exhausted"}
    with pytest.raises(ValueError, match="no probeable candidate"):
        _planner(kernel, num1=3, num2=10, directions=none, exploration_xy=np.zeros((0, 2)))


def test_bad_measurements_are_recorded_and_skipped(kernel):
    planner = _planner(kernel, num1=3, num2=3)
    first = planner.next_target()
    with pytest.warns(UserWarning, match="NaN"):
        assert planner.add_measurement(first, STEAK.contact(first), float("nan")) is False
    second = planner.next_target()
    assert second.index == 1 and not np.array_equal(second.point, first.point)
    failed = ProbeResult(target=second, status="no_contact")
    assert planner.add_measurement(failed) is False
    third = planner.next_target()
    with pytest.warns(UserWarning, match="non-positive"):
        assert planner.add_measurement(third, STEAK.contact(third), -0.1) is False
    with pytest.raises(ValueError, match="no hardness measurements"):
        planner.predict_hardness(CLOUD[:3])
    targets = run_session(planner, STEAK)
    assert [t.phase for t in targets] == [2, 2, 2]
    assert [m.used for m in planner.measurements] == [False] * 3 + [True] * 3
    assert planner.hardness_map().t2.shape == (3, 4)


def test_mismatched_or_late_answers_are_refused_and_the_planner_carries_on(kernel):
    planner = _planner(kernel, num1=2, num2=0)
    first = planner.next_target()
    stale = STEAK.answer(first)
    with pytest.raises(ValueError, match="either a ProbeResult"):
        planner.add_measurement(stale, STEAK.contact(first), 0.1)
    with pytest.raises(ValueError, match="expected a ProbeResult"):
        planner.add_measurement("result")
    planner.add_measurement(stale)
    with pytest.raises(ValueError, match="pending target is 1"):
        planner.add_measurement(stale)
    planner.add_measurement(STEAK.answer(planner.next_target()))
    with pytest.raises(ValueError, match="done"):
        planner.add_measurement(stale)
    with pytest.raises(ValueError, match=r"\(m, 3\)"):
        planner.predict_hardness(np.zeros((4, 2)))
    with pytest.raises(ValueError, match=r"\(m, 2\)"):
        planner.predict_height(np.full((4, 2), np.nan))


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_degenerate_hardness_gives_a_finite_map_and_no_warning_flood(kernel, strategy):
    """One probe, then all probes equal, then a 0 N/mm and a NaN probe: the map stays finite
    and equal to the one value read; the two bad probes give one clear warning each."""
    planner = _planner(kernel, num1=1, num2=6, strategy=strategy)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        first = planner.next_target()
        planner.add_measurement(first, STEAK.contact(first), 0.2)
        one = planner.hardness_map()
        assert np.all(np.isfinite(one.hardness)) and np.allclose(one.hardness, 0.2)
        for _ in range(4):
            target = planner.next_target()
            planner.add_measurement(target, STEAK.contact(target), 0.2)
        equal = planner.hardness_map()
        assert np.all(np.isfinite(equal.hardness_std))
        np.testing.assert_allclose(equal.hardness, 0.2, rtol=1e-9)
    for bad, message in ((0.0, "non-positive"), (float("nan"), "NaN")):
        target = planner.next_target()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            assert planner.add_measurement(target, STEAK.contact(target), bad) is False
        assert len(caught) == 1 and message in str(caught[0].message)
    assert planner.done and np.all(np.isfinite(planner.hardness_map().hardness))
