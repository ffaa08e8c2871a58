"""The paper's claims on a synthetic steak with a known surface and hardness field."""

import numpy as np
import pytest

from hardprobe.planning import TwoLayerGpPlanner
from hardprobe.planning.synthetic import SyntheticSteak, run_session

NOISE = 0.002  # raw cloud noise (m), as a real depth camera's (docs/design.md §5)
OPTIONS = dict(max_kernel_points=200, direction_options={"facet_tolerance": 3 * NOISE})


def _hardness_rmse(planner, steak, points):
    mean, _ = planner.predict_hardness(points)
    return float(np.sqrt(np.mean((mean - steak.hardness(points)) ** 2)))


def test_std_acquisition_beats_random_probing_over_ten_seeds():
    steak = SyntheticSteak()
    surface = steak.sample(2000, noise=0.0, seed=99)
    rmse = {"paper": [], "random": []}
    for seed in range(10):
        cloud = steak.sample(800, noise=NOISE, seed=seed)
        kernel = None
        for strategy in rmse:
            planner = TwoLayerGpPlanner(
                cloud,
                num1=10,
                num2=20,
                strategy=strategy,
                seed=seed,
                height_kernel=kernel,
                **OPTIONS,
            )
            kernel = planner.height_kernel
            assert len(run_session(planner, steak, seed=seed)) == 30
            rmse[strategy].append(_hardness_rmse(planner, steak, surface))
    paper, random = np.mean(rmse["paper"]), np.mean(rmse["random"])
    assert paper < random, rmse
    # Both learn the field: far below the spread of the true hardness (soft 0.05, hard 0.3).
    assert random < 0.25 * np.std(steak.hardness(surface))


def test_gp1_height_beats_the_raw_cloud_noise_and_improves_with_probes():
    steak = SyntheticSteak()
    cloud = steak.sample(800, noise=NOISE, seed=5)
    planner = TwoLayerGpPlanner(cloud, num1=10, num2=5, seed=5, **OPTIONS)
    inside = np.random.default_rng(1).uniform([-0.055, -0.035], [0.055, 0.035], (1000, 2))
    truth = steak.top_z(inside)
    before = np.sqrt(np.mean((planner.predict_height(inside)[0] - truth) ** 2))
    run_session(planner, steak, seed=5)
    after = np.sqrt(np.mean((planner.predict_height(inside)[0] - truth) ** 2))
    assert after < NOISE
    assert after < before
    # Where it was probed GP1 is held to the probe (within 3 probe-noise std, 0.2 mm each).
    probed = np.array([m.contact_point for m in planner.measurements if m.target.phase == 1])
    np.testing.assert_allclose(planner.predict_height(probed[:, :2])[0], probed[:, 2], atol=6e-4)


def test_two_clusters_of_probes_a_factor_100_apart_keep_the_map_within_their_range():
    """Three probes at 1.78 N/mm among five at 0.0174 (the cosmetic bag's hard insert and soft
    fabric), close together as ``travel`` places them: the map (the lognormal median) stays
    within the probed range. The lognormal mean reached 3x the largest probe here, and 1e21 N/mm
    in the benchmark where GP2's signal variance could reach 1000."""
    steak = SyntheticSteak()
    cloud = steak.sample(800, noise=NOISE, seed=6)
    planner = TwoLayerGpPlanner(cloud, num1=8, num2=0, strategy="travel", **OPTIONS)
    while (target := planner.next_target()) is not None:
        hard = 1 <= len(planner.measurements) <= 3
        planner.add_measurement(target, target.point, 1.78 if hard else 0.0174)
    predicted, std = planner.predict_hardness(cloud)
    assert np.all(np.isfinite(std))
    assert predicted.min() > 0.0174 / 1.25 and predicted.max() < 1.25 * 1.78


def test_phase_two_rules_score_what_they_claim():
    """lognormal: the N/mm std of ln k ~ N(mu, s^2); straddle: 1.96 s - |mu - h|, largest near
    the level with a wide interval; ivr: summed squared covariance over the predictive var."""
    from hardprobe.planning.strategies import Posterior, phase2_score

    mu = np.log(np.array([0.05, 0.05, 0.5, 0.16]))
    s = np.array([0.1, 0.5, 0.5, 0.3])
    cov = np.array([[0.01, 0.0, 0.0, 0.02], [0.0, 0.2, 0.01, 0.0]])
    posterior = Posterior(mu, s, float(np.log(0.16)), lambda rows: cov[rows], np.array([0, 1]))
    lognormal = phase2_score("lognormal", posterior)
    np.testing.assert_allclose(lognormal, np.exp(mu + s**2 / 2) * np.sqrt(np.expm1(s**2)))
    assert np.argmax(lognormal) == 2
    straddle = phase2_score("straddle", posterior)
    np.testing.assert_allclose(straddle, 1.96 * s - np.abs(mu - np.log(0.16)))
    assert np.argmax(straddle) == 3
    ivr = phase2_score("ivr", posterior)
    np.testing.assert_allclose(ivr, (cov**2).sum(axis=0) / s**2)
    with pytest.raises(ValueError, match="not a phase-2 rule"):
        phase2_score("paper", posterior)


def test_hybrid_alternates_space_filling_and_following_up_what_reads_harder():
    """hybrid: the std (paper's rule) until the hardest probe reads HYBRID_CONTRAST above the
    median probe, then on every HYBRID_EVERY-th probe the straddle score with the level halfway
    between the two; a soft outlier (a free edge) neither triggers nor moves it."""
    from hardprobe.planning.strategies import HYBRID_CONTRAST, HYBRID_EVERY, Posterior, phase2_score

    mu = np.log(np.array([0.05, 0.05, 0.5, 0.16]))
    s = np.array([0.1, 0.5, 0.5, 0.3])
    base = float(np.log(0.05))

    def score(high, probes):
        posterior = Posterior(mu, s, -10.0, lambda r: None, np.array([0]), base, high, probes)
        return phase2_score("hybrid", posterior)

    for probes in range(2 * HYBRID_EVERY):
        np.testing.assert_allclose(score(base + 0.9 * HYBRID_CONTRAST, probes), s)
        high = base + 2.0
        turn = probes % HYBRID_EVERY == HYBRID_EVERY - 1
        straddle = 1.96 * s - np.abs(mu - (base + 1.0))
        np.testing.assert_allclose(score(high, probes), straddle if turn else s)


def test_hybrid_tivr_follows_up_by_variance_reduction_on_the_boundary():
    """hybrid_tivr: hybrid_ivr's ivr score on the space-filling turns; on the boundary turns
    the variance reduction over the BOUNDARY_POINTS cloud rows most likely on the other side of
    the level (mean of base and hardest), each weighted by that probability; only the eligible
    candidates are scored (the others -inf), in phase 1 at the E1 points' cloud rows."""
    from scipy.stats import norm

    from hardprobe.planning import strategies
    from hardprobe.planning.strategies import HYBRID_EVERY, Posterior, phase2_score

    rng = np.random.default_rng(3)
    n = strategies.BOUNDARY_POINTS + 6
    mu = rng.normal(-2.0, 1.0, n)
    s = rng.uniform(0.1, 1.0, n)
    a = rng.normal(size=(n, n))
    cov = a @ a.T / n
    base, high = -3.0, -1.0
    asked = []

    def covariance(rows, keep=True, columns=None):
        asked.append((rows, keep))
        return cov[rows] if columns is None else cov[rows][:, columns]

    def score(probes, phase1_rows=None, eligible=None):
        kw = {}
        if phase1_rows is not None:
            kw = dict(cloud_mean=mu, cloud_std=s)
        posterior = Posterior(
            mu if phase1_rows is None else mu[phase1_rows],
            s if phase1_rows is None else s[phase1_rows],
            -10.0,
            covariance
            if phase1_rows is None
            else lambda r, keep=True, columns=None: cov[r][
                :, phase1_rows if columns is None else phase1_rows[columns]
            ],
            np.arange(5),
            base,
            high,
            probes,
            **kw,
        )
        return phase2_score("hybrid_tivr", posterior, eligible)

    wrong = norm.cdf(-np.abs(mu + 2.0) / s)
    rows = np.sort(np.argsort(-wrong)[: strategies.BOUNDARY_POINTS])
    expected = (wrong[rows, None] * cov[rows] ** 2).sum(axis=0) / s**2
    turn = HYBRID_EVERY - 1
    np.testing.assert_allclose(score(turn), expected)
    assert asked[-1][1] is False and np.array_equal(asked[-1][0], rows)
    np.testing.assert_allclose(score(turn + 1), (cov[:5] ** 2).sum(axis=0) / s**2)
    cols = np.array([2, 7, 11])
    np.testing.assert_allclose(score(turn, cols), expected[cols])
    eligible = np.arange(n) % 3 == 0
    only = score(turn, eligible=eligible)
    np.testing.assert_allclose(only[eligible], expected[eligible])
    assert np.all(only[~eligible] == -np.inf)
    np.testing.assert_allclose(score(turn, cols, eligible[:3]), [expected[2], -np.inf, -np.inf])


def test_hybrid_ivr_fills_space_by_ivr_and_follows_up_like_hybrid():
    """hybrid_ivr: the ivr score where hybrid takes the std (before two materials are seen, and
    on the turns between the straddle turns), hybrid's straddle score on its turns."""
    from hardprobe.planning.strategies import HYBRID_CONTRAST, HYBRID_EVERY, Posterior, phase2_score

    mu = np.log(np.array([0.05, 0.05, 0.5, 0.16]))
    s = np.array([0.1, 0.5, 0.5, 0.3])
    cov = np.array([[0.01, 0.0, 0.0, 0.02], [0.0, 0.2, 0.01, 0.0]])
    ivr = (cov**2).sum(axis=0) / s**2
    base = float(np.log(0.05))

    def score(strategy, high, probes):
        posterior = Posterior(
            mu, s, -10.0, lambda rows: cov[rows], np.array([0, 1]), base, high, probes
        )
        return phase2_score(strategy, posterior)

    for probes in range(2 * HYBRID_EVERY):
        np.testing.assert_allclose(score("hybrid_ivr", base + 0.9 * HYBRID_CONTRAST, probes), ivr)
        turn = probes % HYBRID_EVERY == HYBRID_EVERY - 1
        got = score("hybrid_ivr", base + 2.0, probes)
        np.testing.assert_allclose(got, score("hybrid", base + 2.0, probes) if turn else ivr)
    assert not np.allclose(ivr, s)


def test_hybrid_spreads_phase_one_over_the_exploration_space():
    """hybrid picks phase 1 by GP2's posterior: its first target is E1's point nearest the
    centroid (no hardness known yet), and its phase-1 targets are not packed next to each
    other (median nearest-neighbour distance at least two E1 grid steps; GP1's height std put
    the catalogue phantom's ten in E1's corners, one step apart)."""
    from scipy.spatial import cKDTree

    steak = SyntheticSteak()
    cloud = steak.sample(400, seed=11)
    planner = TwoLayerGpPlanner(cloud, num1=8, num2=0, strategy="hybrid", seed=4, **OPTIONS)
    e1 = planner.exploration_xy[planner.candidate_mask(1)]
    targets = np.array([t.point[:2] for t in run_session(planner, steak, seed=4)])
    assert len(targets) == 8
    np.testing.assert_allclose(
        targets[0], e1[np.linalg.norm(e1 - e1.mean(axis=0), axis=1).argmin()]
    )
    step = float(np.median(cKDTree(e1).query(e1, k=2)[0][:, 1]))
    assert float(np.median(cKDTree(targets).query(targets, k=2)[0][:, 1])) >= 2 * step


def test_gp2_length_scale_floor_follows_the_probe_spacing():
    """The lower bound is twice the cloud's spacing, raised to PROBE_SPACING_FRACTION of the
    probes' median nearest-neighbour distance; the upper bound is twice the extent."""
    from hardprobe.planning.layers import PROBE_SPACING_FRACTION, length_scale_bounds

    g = np.linspace(0.0, 1.0, 101)
    cloud = np.column_stack([g, 0.5 * g, np.zeros_like(g)])
    spacing = float(np.hypot(0.01, 0.005))
    bounds = length_scale_bounds(cloud)
    np.testing.assert_allclose(bounds[:, 0], 2 * spacing)
    np.testing.assert_allclose(bounds[:2, 1], [2.0, 1.0])
    probes = cloud[::20]
    raised = length_scale_bounds(cloud, probes)
    np.testing.assert_allclose(raised[:, 0], PROBE_SPACING_FRACTION * 20 * spacing)
    assert np.all(raised[:, 1] >= 2 * raised[:, 0])
    np.testing.assert_allclose(length_scale_bounds(cloud, probes[:1]), bounds)
    floored = length_scale_bounds(cloud, probes, floor=np.array([0.0, 0.0, 0.5]))
    np.testing.assert_allclose(floored[:2], raised[:2])
    np.testing.assert_allclose(floored[2], [0.5, 1.0])


def test_gp2_length_floor_holds_the_fitted_length_scale():
    """``hardness_length_floor`` (m) bounds GP2's fitted length scale below, axis by axis."""
    from hardprobe.planning.scaling import InputScaler

    steak = SyntheticSteak()
    cloud = steak.sample(800, noise=NOISE, seed=3)
    floor = 0.3 * InputScaler.from_cloud(cloud).extent
    planner = TwoLayerGpPlanner(
        cloud, 3, 10, "paper", 3, hardness_length_floor=(0.0, 0.0, floor), **OPTIONS
    )
    run_session(planner, steak, seed=3)
    length_scale = planner._gp2.kernel.k1.k2.length_scale
    assert length_scale[2] >= 0.3 - 1e-9


def test_ivr_integrates_over_points_spread_evenly_over_the_whole_cloud():
    """The ivr rules' integration points are farthest-point samples of the whole cloud: every
    cloud point lies within the sampling's last gap of one, and the set reaches the points no
    probe may press (the rim and the sides), where the map is wanted too. The previous subset
    (every k-th probeable index) had none of those, and left cloud points 33 mm from their
    nearest integration point on this steak, against 14 mm."""
    from scipy.spatial import cKDTree

    from hardprobe.planning.planner import INTEGRATION_POINTS, farthest_points

    steak = SyntheticSteak()
    cloud = steak.sample(1500, noise=NOISE, seed=2)
    rows = farthest_points(cloud, INTEGRATION_POINTS)
    assert len(set(rows.tolist())) == INTEGRATION_POINTS
    np.testing.assert_array_equal(rows, farthest_points(cloud, INTEGRATION_POINTS))
    gap = cKDTree(cloud[rows]).query(cloud)[0]
    last = cKDTree(cloud[rows[:-1]]).query(cloud[rows[-1]])[0]
    assert gap.max() <= last + 1e-12
    np.testing.assert_array_equal(np.sort(farthest_points(cloud[:5], 10)), np.arange(5))

    planner = TwoLayerGpPlanner(cloud, num1=2, num2=2, strategy="hybrid_ivr", **OPTIONS)
    probeable = planner.candidate_mask(2)
    integration = planner._integration
    assert np.any(~probeable[integration])
    strided = np.flatnonzero(probeable)[:: np.count_nonzero(probeable) // INTEGRATION_POINTS]
    worst = cKDTree(cloud[strided]).query(cloud)[0].max()
    assert cKDTree(cloud[integration]).query(cloud)[0].max() < 0.5 * worst


def test_largest_equals_the_first_of_a_stable_argsort():
    """hybrid_tivr's boundary rows: the k largest by one partition, ties to the lowest index,
    as the first k of a stable argsort of -values (the rule before it, O(n log n))."""
    from hardprobe.planning.strategies import largest

    rng = np.random.default_rng(4)
    for trial in range(500):
        n, k = int(rng.integers(1, 200)), int(rng.integers(0, 80))
        values = rng.integers(0, 4, n) / 8.0 if trial % 2 else rng.random(n)
        expected = np.sort(np.argsort(-values, kind="stable")[:k])
        assert np.array_equal(largest(values, k), expected)


def test_gp2_target_inputs_move_only_gp2s_rows_onto_the_targets():
    """``hardness_inputs="target"``: GP2 learns each reading at its contact p_WC with the
    coordinate along the probe line set to the target's; GP1, the refined cloud and T2 keep
    the contact. The contacts here sit a hardness-dependent depth along the line (as the
    penetration-corrected contacts do) and 0.05 mm off it."""
    from hardprobe.frames import direction_vector
    from hardprobe.planning.planner import HARDNESS_INPUTS

    steak = SyntheticSteak()
    cloud = steak.sample(800, noise=NOISE, seed=4)
    planners = {
        inputs: TwoLayerGpPlanner(cloud, 3, 8, "random", 4, hardness_inputs=inputs, **OPTIONS)
        for inputs in HARDNESS_INPUTS
    }
    expected = []
    while not planners["contact"].done:
        targets = [p.next_target() for p in planners.values()]
        target = targets[0]
        assert all(t.point.tolist() == target.point.tolist() for t in targets)
        d = direction_vector(target.direction)
        k = float(steak.hardness(target.point[None])[0])
        side = np.cross(d, [1.0, 0.0, 0.0] if abs(d[0]) < 0.5 else [0.0, 1.0, 0.0])
        contact = target.point + (0.3e-3 + 1e-4 / k) * d + 5e-5 * side / np.linalg.norm(side)
        for p in planners.values():
            p.add_measurement(p.next_target(), contact, k)
        expected.append(contact - np.dot(contact - target.point, d) * d)
    assert {t.direction for t in (m.target for m in planners["contact"].measurements)} != {"z-"}
    moved, kept = planners["target"], planners["contact"]
    np.testing.assert_allclose(
        np.array(moved._gp2._X), moved._gp2.scaler.xyz(np.array(expected)), atol=1e-12
    )
    contacts = np.array([m.contact_point for m in kept.measurements])
    np.testing.assert_allclose(np.array(kept._gp2._X), kept._gp2.scaler.xyz(contacts), atol=1e-12)
    assert not np.allclose(np.array(moved._gp2._X), np.array(kept._gp2._X))
    maps = [p.hardness_map() for p in (moved, kept)]
    np.testing.assert_array_equal(maps[0].points, maps[1].points)
    np.testing.assert_array_equal(maps[0].t2, maps[1].t2)
    xy = cloud[:50, :2]
    np.testing.assert_array_equal(moved.predict_height(xy)[0], kept.predict_height(xy)[0])
    with pytest.raises(ValueError, match=r"unknown hardness_inputs 'surface'; expected one of"):
        TwoLayerGpPlanner(cloud, 3, 8, hardness_inputs="surface", **OPTIONS)
