"""The approach's slow zone from the expected surface's uncertainty (docs/design.md §4).

The ball approaches fast until its surface is the slow zone's length from the expected
surface, then at ``approach_speed_mm_s``. The length is ``approach_sigmas`` standard
deviations of the expected surface point along the direction plus ``approach_margin_mm``,
never less than ``approach_min_mm`` nor more than the standoff allows; without a std, the
protocol's fixed ``approach_distance_mm``. A surface nearer than that is still caught at the
force threshold, at the fast speed (the contact point is taken at the first reading above
it; the press then starts from the contact point).

For lateral targets the std is the cloud's own spread along the direction about the target
(:func:`cloud_spread`): the camera's depth noise on that face.
"""

from __future__ import annotations

import numpy as np

from hardprobe.frames import BALL_RADIUS
from hardprobe.probing.protocol import ProbeProtocol

#: Fewest neighbours :func:`cloud_spread` needs for a std.
_MIN_NEIGHBOURS = 5


def slow_zone_mm(protocol: ProbeProtocol, surface_std: float | None) -> float:
    """Length (mm) of the slow zone before the expected surface for a surface std (m)."""
    if surface_std is None:
        return float(protocol.approach_distance_mm)
    length = protocol.approach_sigmas * 1e3 * surface_std + protocol.approach_margin_mm
    most = protocol.standoff_mm - 1e3 * BALL_RADIUS
    return float(min(max(length, protocol.approach_min_mm), most))


def cloud_spread(points: np.ndarray, point, direction, radius: float = 0.005) -> float | None:
    """Std (m) along the unit vector ``direction`` of the cloud points (W, m) within ``radius``
    (m) of ``point`` across it and within ``radius`` along it; None with fewer than 5."""
    p = np.asarray(points, dtype=float).reshape(-1, 3) - np.asarray(point, dtype=float)
    u = np.asarray(direction, dtype=float).reshape(3)
    along = p @ u
    across = np.linalg.norm(p - np.outer(along, u), axis=1)
    near = (across <= radius) & (np.abs(along) <= radius)
    if np.count_nonzero(near) < _MIN_NEIGHBOURS:
        return None
    return float(np.std(along[near]))
