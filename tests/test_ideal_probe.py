"""The ideal probe against the analytic hydroelastic law F(d) = (E/H) pi d^2 (R - d/3)."""

import numpy as np
import pytest
from scipy.optimize import brentq

from hardprobe.frames import BALL_RADIUS
from hardprobe.probing.hardness import fit_slope
from hardprobe.probing.protocol import ProbeProtocol
from hardprobe.station.ideal_probe import IdealProbe
from hardprobe.station.scenario import load_scenario

MODULUS = 1.0e6
SIZE = np.array([0.10, 0.08, 0.06])  # H = 3 cm, the smallest half-size
H = SIZE.min() / 2


def analytic_force(depth: float) -> float:
    return MODULUS / H * np.pi * depth**2 * (BALL_RADIUS - depth / 3)


@pytest.fixture(scope="module")
def scenario(tmp_path_factory):
    sdf = tmp_path_factory.mktemp("ideal") / "block.sdf"
    sx, sy, sz = SIZE
    sdf.write_text(
        f"""<?xml version="1.0"?>
<sdf version="1.9"><model name="block"><link name="block">
<collision name="body"><pose>0 0 {sz / 2} 0 0 0</pose>
<geometry><box><size>{sx} {sy} {sz}</size></box></geometry>
<drake:proximity_properties><drake:compliant_hydroelastic/>
<drake:hydroelastic_modulus>{MODULUS}</drake:hydroelastic_modulus>
<drake:mesh_resolution_hint>0.01</drake:mesh_resolution_hint>
</drake:proximity_properties></collision>
</link></model></sdf>"""
    )
    return load_scenario(data=f"object: {{name: {sdf}}}")


@pytest.fixture(scope="module")
def ideal(scenario):
    return IdealProbe(scenario)


# The ball's R/10 surface mesh costs ~3 % at 0.3 mm (a cap only a few triangles wide).
@pytest.mark.parametrize(
    ("depth_mm", "rel"), [(0.3, 0.04), (1.0, 0.02), (2.0, 0.02), (3.0, 0.03), (4.0, 0.03)]
)
def test_force_matches_the_analytic_law(ideal, depth_mm, rel):
    depth = 1e-3 * depth_mm
    top = np.array([0.01, 0.0, SIZE[2] + BALL_RADIUS - depth])
    assert ideal.force(top, "z-") == pytest.approx(analytic_force(depth), rel=rel)
    side = np.array([-SIZE[0] / 2 - BALL_RADIUS + depth, 0.0, 0.03])
    assert ideal.force(side, "x+") == pytest.approx(analytic_force(depth), rel=rel)


def test_no_force_out_of_contact(ideal):
    assert ideal.force([0.0, 0.0, SIZE[2] + BALL_RADIUS + 1e-4], "z-") == 0.0


def test_probe_follows_the_protocol(ideal):
    protocol = ProbeProtocol()
    result = ideal.probe([0.0, 0.01, SIZE[2]], "z-")
    assert result.status == "ok"
    assert result.displacement_mm == pytest.approx(np.arange(11) * 0.4)
    d_threshold = brentq(lambda d: analytic_force(d) - protocol.contact_threshold_n, 0, 1e-3)
    assert result.contact_point[2] == pytest.approx(SIZE[2] - d_threshold, abs=2e-5)
    assert result.force_n[0] > protocol.contact_threshold_n
    depths = d_threshold + 1e-3 * result.displacement_mm
    expected = fit_slope(result.displacement_mm, [analytic_force(d) for d in depths]).slope
    assert result.hardness_n_per_mm == pytest.approx(expected, rel=0.02)
    assert result.extra["fit_quadratic_c"] > 0


def test_empty_space_is_no_contact(ideal):
    result = ideal.probe([0.0, 0.0, SIZE[2] + 0.05], "z-")
    assert result.status == "no_contact"
    assert result.contact_point is None


def test_overload_keeps_the_samples_below_the_limit(scenario):
    low_limit = IdealProbe(scenario, ProbeProtocol(force_limit_n=1.0))
    result = low_limit.probe([0.0, 0.0, SIZE[2]], "z-")
    assert result.status == "overload"
    assert result.force_n.max() <= 1.0
    assert 3 <= result.force_n.size < 11


def test_bad_direction_raises(ideal):
    with pytest.raises(ValueError, match="unit vector"):
        ideal.force([0.0, 0.0, 0.1], [0.0, 0.0, -3.0])
    with pytest.raises(ValueError, match="unknown probe direction"):
        ideal.probe([0.0, 0.0, 0.1], "z+")


def test_the_ideal_probe_estimates_its_penetration_at_contact_as_the_controller_does(ideal):
    """The crossing of the threshold lies inside the surface; the square-law extrapolation of
    the curve puts the surface back within 0.1 mm of the true top."""
    result = ideal.probe(np.array([0.01, 0.0, SIZE[2]]), "z-")
    crossing_depth_mm = 1e3 * (SIZE[2] - result.contact_point[2])
    assert crossing_depth_mm > 0.05
    assert result.extra["penetration_mm"] == pytest.approx(crossing_depth_mm, abs=0.1)
