"""The two-material hardness map (``hardness_map_model="two_material"``), issue 12 round 12."""

import warnings

import numpy as np
import pytest
from test_planner_lattice import PHANTOM, _phantom_layer

from hardprobe.planning import TwoLayerGpPlanner
from hardprobe.planning.synthetic import SyntheticSteak, run_session
from hardprobe.planning.two_material import TwoMaterialMap, split_materials

OPTIONS = dict(max_kernel_points=200, direction_options={"facet_tolerance": 0.006})
SOFT, HARD = 0.035, 0.5


CLOUD = SyntheticSteak().sample(800, noise=0.002, seed=1)


def _planner(num1: int, num2: int, **kwargs) -> TwoLayerGpPlanner:
    """A planner on ``CLOUD`` (GP1's kernel learned once, see ``_height_kernel``)."""
    return TwoLayerGpPlanner(
        CLOUD, num1, num2, seed=0, height_kernel=_height_kernel(), **OPTIONS, **kwargs
    )


def _height_kernel(cache: dict = {}):  # noqa: B006  (one fit for every test)
    if "kernel" not in cache:
        cache["kernel"] = TwoLayerGpPlanner(CLOUD, 1, 0, **OPTIONS).height_kernel
    return cache["kernel"]


def _feed(planner: TwoLayerGpPlanner, readings: list[float]) -> TwoLayerGpPlanner:
    """Answers the planner's targets with the synthetic steak's contacts and ``readings``."""
    for k in readings:
        target = planner.next_target()
        planner.add_measurement(target, SyntheticSteak().contact(target), k)
    return planner


def _top_grid(steak: SyntheticSteak, inset: float = 0.01) -> np.ndarray:
    g = np.mgrid[
        -steak.length / 2 + inset : steak.length / 2 - inset : 0.002,
        -steak.width / 2 + inset : steak.width / 2 - inset : 0.002,
    ]
    xy = np.column_stack([g[0].ravel(), g[1].ravel()])
    return np.column_stack([xy, steak.top_z(xy)])


def test_split_finds_a_base_and_a_harder_material_only_when_they_are_clear():
    rng = np.random.default_rng(0)
    one = np.log(0.05) + 0.1 * rng.normal(size=40)
    assert split_materials(one) is None
    assert split_materials(np.log(0.05) + rng.uniform(-1.0, 1.0, 40)) is None
    assert split_materials(np.full(40, np.log(0.05))) is None
    assert split_materials(np.log([0.035, 0.5, 0.5])) is None
    assert split_materials(np.log([0.05] * 20 + [0.054] * 20)) is None
    y = np.concatenate(
        [np.log(SOFT) + 0.02 * rng.normal(size=32), np.log(HARD) + 0.2 * rng.normal(size=8)]
    )
    split = split_materials(y)
    np.testing.assert_array_equal(split.hard_mask, np.arange(40) >= 32)
    assert split.base == pytest.approx(np.log(SOFT), abs=0.02)
    assert split.hard == pytest.approx(np.log(HARD), abs=0.2)
    assert split.base < split.threshold < split.hard
    assert split_materials(-y) is None, "a few low readings (seams) are not a harder material"


def test_one_material_leaves_the_map_gp2s_exactly():
    steak = SyntheticSteak(soft=0.05, hard=0.05)
    default, two = _planner(5, 10), _planner(5, 10, hardness_map_model="two_material")
    for planner in (default, two):
        run_session(planner, steak, noise=0.1)
    points = _top_grid(steak)
    assert two.material_split is None
    for a, b in zip(default.predict_hardness(points), two.predict_hardness(points), strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(default.hardness_map().hardness, two.hardness_map().hardness)


#: The palpation phantom's inclusions (models/objects/palpation_phantom.sdf): centre x, y and
#: radius (m); the pad's top is at 20 mm, where its probes' contacts lie at 20.34 mm.
INCLUSIONS = np.array(
    [(-0.035, 0.015, 0.012), (0.0, -0.022, 0.010), (0.035, -0.01, 0.015), (0.005, 0.022, 0.006)]
)


def _phantom_top() -> tuple[np.ndarray, np.ndarray]:
    """A 2 mm grid over the phantom's top (m, 3) and each node's distance (m) outside the
    nearest inclusion's rim (negative inside)."""
    g = np.mgrid[-0.055:0.0551:0.002, -0.035:0.0351:0.002]
    xy = np.column_stack([g[0].ravel(), g[1].ravel()])
    gap = np.linalg.norm(xy[:, None, :] - INCLUSIONS[None, :, :2], axis=2) - INCLUSIONS[:, 2]
    return np.column_stack([xy, np.full(len(xy), 0.02034)]), gap.min(axis=1)


def test_phantom_probes_get_back_the_hard_region_gp2_smooths_away():
    """The phantom's seed-2 probes (all four inclusions probed): GP2's fit is the flat
    large-noise optimum (noise 0.78 in ln k, 2.4 times under the step between the materials),
    so its map has no hard region and lifts the pad by half; the two-material map finds the
    inclusions' layout (IoU against the true discs) and keeps the pad at its level."""
    layer = _phantom_layer()
    X, y = layer.training_set()
    model = TwoMaterialMap()
    assert model.fit(X, y, layer.length_bounds, layer.noise_std())
    assert np.exp(model.split.base) == pytest.approx(SOFT, rel=0.1)
    points, gap = _phantom_top()
    low, high = layer.probed_range()
    maps = {
        "two": np.exp(model.predict(layer.scaler.xyz(points), low, high)[0]),
        "gp2": np.exp(layer.predict(points)[0]),
    }
    threshold, inside, pad = np.sqrt(SOFT * 0.3), gap <= 0.0, gap > 0.008
    iou = {
        name: np.sum((k > threshold) & inside) / np.sum((k > threshold) | inside)
        for name, k in maps.items()
    }
    assert iou["gp2"] < 0.05 and iou["two"] > 0.35, iou
    assert np.median(maps["two"][pad]) == pytest.approx(SOFT, rel=0.1)
    assert np.median(maps["gp2"][pad]) > 1.4 * SOFT
    at_pad_probes = PHANTOM[:, 3] < 0.04
    np.testing.assert_allclose(
        np.exp(model.predict(layer.scaler.xyz(PHANTOM[at_pad_probes, :3]), low, high)[0]),
        PHANTOM[at_pad_probes, 3],
        rtol=0.05,
    )


def test_a_step_gp2_resolves_keeps_gp2s_map():
    """The same probes with a white noise GP2 would call small: the map stays GP2's."""
    layer = _phantom_layer()
    X, y = layer.training_set()
    model = TwoMaterialMap()
    assert split_materials(y) is not None
    assert not model.fit(X, y, layer.length_bounds, gp2_noise=0.05)
    assert model.split is None
    with pytest.raises(ValueError, match="GP2's"):
        model.predict(X, *layer.probed_range())


def test_degenerate_probes_give_a_finite_map_without_a_warning_flood():
    """One probe and six equal readings (the map stays GP2's), and a NaN among two clear
    materials (the planner's own one warning): finite maps, no other warning."""
    points = _top_grid(SyntheticSteak())
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        one = _feed(_planner(1, 0, hardness_map_model="two_material"), [SOFT])
        equal = _feed(_planner(6, 0, hardness_map_model="two_material"), [SOFT] * 6)
        with_nan = _feed(
            _planner(6, 0, hardness_map_model="two_material"), [SOFT, HARD, np.nan, SOFT, HARD]
        )
        for planner in (one, equal, with_nan):
            k, s = planner.predict_hardness(points)
            assert np.all(np.isfinite(k)) and np.all(np.isfinite(s))
            assert np.all(np.isfinite(planner.hardness_map().hardness))
        assert one.material_split is None and equal.material_split is None
    assert len(caught) == 1 and "NaN hardness" in str(caught[0].message), caught


def test_the_map_model_option_is_validated():
    with pytest.raises(ValueError, match="unknown hardness_map_model 'steps'"):
        _planner(3, 5, hardness_map_model="steps")
    assert _planner(3, 5).hardness_map_model == "gp2"
