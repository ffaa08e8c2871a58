"""The feature-size lattice (``feature_radius``) and GP2's fit options (``hardness_warm_start``,
``hardness_noise_max``), issue 12 round 10."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from hardprobe.perception import distance_to_outline, object_outline
from hardprobe.planning import TwoLayerGpPlanner
from hardprobe.planning.layers import HardnessLayer
from hardprobe.planning.planner import farthest_points
from hardprobe.planning.scaling import InputScaler
from hardprobe.planning.strategies import covering_lattice
from hardprobe.planning.synthetic import SyntheticSteak, run_session

NOISE = 0.002
OPTIONS = dict(max_kernel_points=200, direction_options={"facet_tolerance": 3 * NOISE})

#: The contact points (m) and readings (N/mm) of a default session on the palpation phantom
#: with ``feature_radius=0.01`` (benchmark seed 2, the ideal probe): a soft pad (0.035 N/mm)
#: and a few probes on its hard inclusions (0.18-0.61 N/mm).
PHANTOM = np.array(
    [
        (0.00000, -0.01000, 0.02034, 0.0368),
        (0.05000, 0.02000, 0.02034, 0.0353),
        (-0.05000, 0.02000, 0.02034, 0.0353),
        (0.04500, -0.02500, 0.02034, 0.0353),
        (-0.04500, -0.02500, 0.02034, 0.0353),
        (-0.01500, 0.02000, 0.02034, 0.0353),
        (0.02000, 0.02000, 0.02034, 0.0353),
        (-0.02000, -0.03000, 0.02034, 0.0353),
        (0.00000, -0.03000, 0.01955, 0.3221),
        (0.00500, -0.03000, 0.01969, 0.1831),
        (-0.03329, -0.00945, 0.02034, 0.0353),
        (0.00245, -0.03122, 0.01972, 0.1726),
        (0.03504, -0.00874, 0.02034, 0.2846),
        (0.02459, -0.00883, 0.02034, 0.2846),
        (0.00844, 0.00619, 0.02034, 0.0353),
        (0.03085, 0.00274, 0.02034, 0.2058),
        (-0.01687, -0.00928, 0.02034, 0.0353),
        (0.02660, -0.01877, 0.02034, 0.2627),
        (-0.02501, 0.00701, 0.01962, 0.0661),
        (0.02232, -0.03268, 0.02034, 0.0353),
        (0.00113, 0.02046, 0.01922, 0.3878),
        (0.01028, 0.03086, 0.02034, 0.0353),
        (-0.04922, -0.00902, 0.02034, 0.0353),
        (0.01996, -0.03115, 0.02034, 0.0353),
        (0.05087, -0.00910, 0.02034, 0.0583),
        (0.01622, -0.02181, 0.02034, 0.0353),
        (-0.04374, 0.00657, 0.01947, 0.1072),
        (0.01768, -0.01285, 0.02034, 0.0353),
        (0.03443, 0.02128, 0.02034, 0.0353),
        (0.03086, -0.02254, 0.02034, 0.2142),
        (-0.03563, 0.02074, 0.01920, 0.6113),
        (0.00761, -0.01526, 0.01999, 0.1159),
        (-0.00907, 0.00709, 0.02034, 0.0353),
        (0.04881, 0.02851, 0.02034, 0.0353),
        (0.04234, 0.00595, 0.02034, 0.0353),
        (0.05250, 0.02517, 0.02034, 0.0353),
        (-0.00792, -0.02297, 0.01955, 0.3207),
        (0.01620, 0.02741, 0.02034, 0.0353),
        (-0.02517, -0.02339, 0.02034, 0.0353),
        (0.04934, 0.02525, 0.02034, 0.0353),
    ]
)


def test_covering_lattice_covers_with_fewer_nodes_than_farthest_points():
    g = np.mgrid[-0.055:0.0551:0.001, -0.033:0.0331:0.001]
    xy = np.column_stack([g[0].ravel(), g[1].ravel()])
    radius = 0.01
    nodes = covering_lattice(xy, radius)
    assert {tuple(row) for row in nodes} <= {tuple(row) for row in xy}
    # Snapping a node to the nearest point moves it by at most half the 1 mm spacing.
    assert cKDTree(nodes).query(xy)[0].max() <= radius + 1e-3
    fps = farthest_points(np.column_stack([xy, np.zeros(len(xy))]), len(xy))
    gap = np.array([cKDTree(xy[fps[:k]]).query(xy)[0].max() for k in range(1, 3 * len(nodes))])
    needed = int(np.argmax(gap <= radius + 1e-3)) + 1
    assert len(nodes) < 0.75 * needed, (len(nodes), needed)
    with pytest.raises(ValueError, match="radius"):
        covering_lattice(xy, 0.0)


def test_feature_radius_probes_cover_the_top_before_the_rule_takes_over():
    """One material (no boundary turns): the first probes, of both phases, take the lattice
    nodes, so every z- candidate a feature's radius inside the outline has a probe within
    about that radius; the default's first as many probes leave a wider gap."""
    steak = SyntheticSteak(soft=0.1, hard=0.1)
    cloud = steak.sample(1500, noise=NOISE, seed=6)
    radius = 0.015
    planners = {
        r: TwoLayerGpPlanner(cloud, 6, 14, "hybrid_ivr", 6, feature_radius=r, **OPTIONS)
        for r in (radius, None)
    }
    lattice = planners[radius]._lattice
    assert 4 <= len(lattice) <= 20
    above = planners[radius].candidate_mask(2) & (planners[radius].directions == "z-")
    xy = cloud[above, :2]
    inner = xy[distance_to_outline(xy, object_outline(cloud)) >= radius]
    gaps = {}
    for r, planner in planners.items():
        targets = run_session(planner, steak, seed=6)
        first = np.array([t.point[:2] for t in targets[: len(lattice)]])
        gaps[r] = cKDTree(first).query(inner)[0].max()
        if r is not None:
            assert all(t.direction == "z-" for t in targets[: len(lattice)])
            np.testing.assert_array_less(cKDTree(first).query(lattice)[0], 0.5 * radius)
    assert gaps[radius] <= 1.25 * radius < gaps[None], gaps


def _layer(**kwargs):
    g = np.mgrid[-0.06:0.0601:0.003, -0.04:0.0401:0.003]
    candidates = np.column_stack([g[0].ravel(), g[1].ravel(), np.full(g[0].size, 0.02)])
    return HardnessLayer(InputScaler.from_cloud(candidates), candidates, **kwargs)


def _phantom_layer(**kwargs):
    """:func:`_layer` with every probe of ``PHANTOM`` added."""
    layer = _layer(**kwargs)
    for row in PHANTOM:
        layer.add(row[:3], row[3])
    return layer


def test_warm_start_keeps_the_phantoms_hard_probes_and_does_not_depend_on_queries():
    """From the fixed start alone, GP2's fit to the phantom's 40 probes is a flat large-noise
    optimum (noise std ~0.6 of ln k's spread): every hard probe is smoothed away. Starting
    also from the fit of five probes earlier finds a larger likelihood with a small noise, and
    the same fit whether or not the layer was queried in between."""
    cold, warm, queried = _layer(), _layer(warm_start=True), _layer(warm_start=True)
    for row in PHANTOM:
        for layer in (cold, warm, queried):
            layer.add(row[:3], row[3])
        queried.kernel  # noqa: B018  (fits the model in force now)
    assert cold.noise_var() > 0.5
    assert warm.noise_var() < 0.1
    np.testing.assert_allclose(warm.kernel.theta, queried.kernel.theta)
    hard = PHANTOM[:, 3] > 0.3
    predicted = np.exp(warm.predict(PHANTOM[hard, :3])[0])
    np.testing.assert_allclose(predicted, PHANTOM[hard, 3], rtol=0.35)


def test_noise_max_bounds_the_fitted_noise_in_ln_k():
    cold, capped = _phantom_layer(), _phantom_layer(noise_max=0.1)
    assert cold.noise_std() > 0.3
    assert capped.noise_std() <= 0.1 * (1 + 1e-6)
    with pytest.raises(ValueError, match="noise_max"):
        _layer(noise_max=0.0)


def test_lateral_z_floor_is_the_lateral_candidates_span_at_most_the_inset():
    steak = SyntheticSteak(height=0.05)
    cloud = steak.sample(1500, noise=NOISE, seed=8)
    planner = TwoLayerGpPlanner(cloud, 3, 10, "paper", 8, hardness_z_floor="lateral", **OPTIONS)
    dirs = planner.directions
    lateral = planner.candidate_mask(2) & np.array([d not in (None, "z-") for d in dirs])
    assert np.count_nonzero(lateral) > 10
    span = float(np.ptp(cloud[lateral, 2]))
    expected = min(planner.edge_inset, span)
    assert expected > 0.003
    np.testing.assert_allclose(planner.hardness_length_floor, [0.0, 0.0, expected])
    run_session(planner, steak, seed=8)
    extent = InputScaler.from_cloud(cloud).extent
    assert planner._gp2.kernel.k1.k2.length_scale[2] >= expected / extent - 1e-9
    # Only z- candidates: no lateral span, no floor beyond the data's own.
    top_only = [d if d in (None, "z-") else None for d in dirs]
    flat = TwoLayerGpPlanner(
        cloud, 3, 10, "paper", 8, directions=top_only, hardness_z_floor="lateral", **OPTIONS
    )
    np.testing.assert_allclose(flat.hardness_length_floor, [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="unknown hardness_z_floor"):
        TwoLayerGpPlanner(cloud, 3, 10, hardness_z_floor="top", **OPTIONS)


def test_noise_refit_replaces_only_fits_above_its_bound():
    """``noise_refit``: the phantom's large-noise fit is replaced by the fit bounded at it; a
    fit under the bound (a smooth field) is the same kernel as without the option."""
    plain, refit = _phantom_layer(), _phantom_layer(noise_refit=0.2)
    assert plain.noise_std() > 0.2
    assert refit.noise_std() <= 0.2 * (1 + 1e-6)
    rng = np.random.default_rng(3)
    smooth = [_layer(), _layer(noise_refit=0.2)]
    for x, y in rng.uniform([-0.05, -0.03], [0.05, 0.03], (20, 2)):
        for layer in smooth:
            layer.add(np.array([x, y, 0.02]), 0.1 * np.exp(5.0 * x))
    assert smooth[0].noise_std() < 0.2
    np.testing.assert_array_equal(smooth[0].kernel.theta, smooth[1].kernel.theta)
    with pytest.raises(ValueError, match="noise_refit"):
        _layer(noise_refit=-1.0)
