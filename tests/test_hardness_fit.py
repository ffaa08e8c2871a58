"""The hardness fits: exact on lines, the documented chord behaviour on square-law data."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hardprobe.probing.hardness import fit_curve, fit_power, fit_slope
from hardprobe.probing.protocol import ProbeProtocol

D = np.linspace(0.0, 4.0, 11)


@given(
    slope=st.floats(0.001, 100.0),
    intercept=st.floats(-1.0, 1.0),
    offset=st.floats(0.0, 2.0),
)
def test_slope_is_exact_on_linear_data(slope, intercept, offset):
    d = D + offset
    fit = fit_slope(d, slope * d + intercept)
    assert fit.slope == pytest.approx(slope, rel=1e-9)
    assert fit.intercept == pytest.approx(intercept, abs=1e-9 * max(1.0, slope))
    assert fit.r2 == pytest.approx(1.0, abs=1e-12)
    assert fit.residual_rms < 1e-9 * max(1.0, slope)


def test_slope_of_square_law_is_the_chord():
    c = 0.3
    fit = fit_slope(D, c * D**2)
    # Symmetric grid about m = 2 mm: slope 2 c m = c * 4 mm, intercept c (var(d) - m^2).
    assert fit.slope == pytest.approx(c * 4.0, rel=1e-12)
    assert fit.intercept == pytest.approx(c * (np.var(D) - 4.0), rel=1e-12)
    assert fit.intercept < 0
    assert 0.9 < fit.r2 < 1.0


def test_slope_of_square_law_grows_with_the_start_depth():
    # A contact detected d0 deep shifts the window: slope c (2 d0 + D).
    c, d0 = 0.3, 0.5
    fit = fit_slope(D, c * (D + d0) ** 2)
    assert fit.slope == pytest.approx(c * (2 * d0 + 4.0), rel=1e-12)


def test_power_fits_recover_their_laws():
    for exponent, c in ((2.0, 0.25), (1.5, 0.7)):
        fit = fit_power(D, c * D**exponent, exponent)
        assert fit.c == pytest.approx(c, rel=1e-12)
        assert fit.r2 == pytest.approx(1.0, abs=1e-12)
    curve = fit_curve(D, 0.25 * D**2)
    assert curve.quadratic.c == pytest.approx(0.25)
    assert curve.hertz.r2 < curve.quadratic.r2
    extra = curve.as_dict()
    assert extra["fit_quadratic_c"] == pytest.approx(0.25)
    assert extra["fit_intercept_n"] == pytest.approx(curve.linear.intercept)


def test_noisy_line_has_r2_below_one_and_rms_near_noise():
    rng = np.random.default_rng(0)
    d = np.linspace(0, 4, 401)
    fit = fit_slope(d, 0.5 * d + rng.normal(0, 0.01, d.size))
    assert fit.slope == pytest.approx(0.5, abs=0.002)
    assert fit.r2 < 1.0
    assert fit.residual_rms == pytest.approx(0.01, rel=0.15)


def test_constant_force_gives_nan_r2():
    fit = fit_slope(D, np.full(D.size, 0.1))
    assert fit.slope == pytest.approx(0.0, abs=1e-12)
    assert math.isnan(fit.r2)


@pytest.mark.parametrize(
    ("d", "f", "match"),
    [
        ([0.0, 1.0], [0.0], "lengths differ"),
        ([0.0], [0.0], "at least 2"),
        ([1.0, 1.0], [0.0, 1.0], "two different"),
        ([0.0, np.nan], [0.0, 1.0], "finite"),
    ],
)
def test_bad_curves_raise(d, f, match):
    with pytest.raises(ValueError, match=match):
        fit_slope(d, f)


def test_power_fit_rejects_bad_input():
    with pytest.raises(ValueError, match="exponent"):
        fit_power(D, D, 0.0)
    with pytest.raises(ValueError, match="positive displacement"):
        fit_power([0.0, -1.0], [0.0, 0.0], 2.0)


def test_protocol_defaults_and_validation():
    protocol = ProbeProtocol()
    assert protocol.n_samples == 11
    assert protocol.n_steps == 10
    with pytest.raises(ValueError, match="whole number"):
        ProbeProtocol(press_step_mm=0.3)
    with pytest.raises(ValueError, match="force_limit_n"):
        ProbeProtocol(force_limit_n=-1.0)
    with pytest.raises(ValueError, match="integer"):
        ProbeProtocol(debounce_samples=2.5)
    with pytest.raises(ValueError, match="approach_distance"):
        ProbeProtocol(approach_distance_mm=20.0)


def test_contact_penetration_is_recovered_from_a_square_law_curve():
    from hardprobe.probing.hardness import contact_penetration_mm

    d = np.arange(11) * 0.4
    for delta in (0.0, 0.4, 1.06):
        f = 0.05 * (d + delta) ** 2
        assert contact_penetration_mm(d, f) == pytest.approx(delta, abs=1e-9)
    assert np.isnan(contact_penetration_mm(d[:2], (0.05 * d**2)[:2]))
    assert np.isnan(contact_penetration_mm(d, np.zeros_like(d)))


def test_the_planner_learns_the_surface_behind_the_threshold_crossing():
    from hardprobe.planning.planner import surface_point
    from hardprobe.probing.records import ProbeResult, ProbeTarget

    target = ProbeTarget(0, 2, [0.06, 0.0, 0.01], "x-")
    result = ProbeResult(
        target,
        "ok",
        contact_point=[0.059, 0.0, 0.01],
        hardness_n_per_mm=0.1,
        extra={"penetration_mm": 1.0},
    )
    # x- moves in -x: the surface is 1 mm back, towards +x.
    np.testing.assert_allclose(surface_point(result), [0.060, 0.0, 0.01])
    plain = ProbeResult(target, "ok", contact_point=[0.059, 0.0, 0.01], hardness_n_per_mm=0.1)
    np.testing.assert_allclose(surface_point(plain), [0.059, 0.0, 0.01])


def test_a_hertz_curve_needs_the_hertz_exponent_for_its_penetration():
    """The real cell's law (n = 1.5): the hydroelastic exponent would misread it."""
    from hardprobe.probing.hardness import CONTACT_LAW_EXPONENT, contact_penetration_mm

    d = np.arange(11) * 0.4
    f = 0.05 * (d + 0.5) ** 1.5
    hertz = CONTACT_LAW_EXPONENT["hardware"]
    assert contact_penetration_mm(d, f, hertz) == pytest.approx(0.5, abs=1e-9)
    assert abs(contact_penetration_mm(d, f, CONTACT_LAW_EXPONENT["sim"]) - 0.5) > 0.1
