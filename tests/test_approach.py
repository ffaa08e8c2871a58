"""The approach's slow zone from the expected surface's std, and the cloud's spread."""

import numpy as np
import pytest

from hardprobe.probing.approach import cloud_spread, slow_zone_mm
from hardprobe.probing.protocol import ProbeProtocol


def test_slow_zone_is_sigmas_plus_margin_within_its_bounds():
    p = ProbeProtocol()
    assert slow_zone_mm(p, None) == p.approach_distance_mm
    assert slow_zone_mm(p, 0.0) == p.approach_min_mm == 2.0
    assert slow_zone_mm(p, 0.001) == pytest.approx(3 * 1.0 + 1.0)
    assert slow_zone_mm(p, 0.1) == pytest.approx(p.standoff_mm - 2.5)


def test_cloud_spread_measures_the_noise_along_the_direction():
    rng = np.random.default_rng(0)
    yz = rng.uniform(-0.02, 0.02, (4000, 2))
    x = 0.05 + rng.normal(0.0, 0.001, 4000)
    points = np.column_stack([x, yz])
    spread = cloud_spread(points, (0.05, 0.0, 0.0), np.array([-1.0, 0.0, 0.0]))
    assert spread == pytest.approx(0.001, rel=0.15)
    assert cloud_spread(points, (0.05, 0.5, 0.0), np.array([-1.0, 0.0, 0.0])) is None


def test_protocol_refuses_a_minimum_beyond_the_standoff():
    with pytest.raises(ValueError, match="approach_min_mm"):
        ProbeProtocol(approach_min_mm=20.0)
