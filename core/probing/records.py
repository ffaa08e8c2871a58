"""The messages that pass between the planner, the probe controller and the session log.

A :class:`ProbeTarget` is what the planner asks for; a :class:`ProbeResult` is what the
probe controller reports when that probe ends. Both carry the target's sequence number
``index`` so a LeafSystem can tell a new message from the one it has already handled.
Points are in the world frame W (m); hardness in N/mm (docs/design.md §§2, 8).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hardprobe.frames import DIRECTION_NAMES

#: Probe end states (docs/design.md §8); faults are ``fault:<kind>``
#: (:mod:`hardprobe.probing.faults`).
STATUSES: tuple[str, ...] = ("ok", "overload", "no_contact", "unreachable", "timeout")


@dataclass(frozen=True)
class ProbeTarget:
    """One probe the planner asks for.

    Attributes:
        index: sequence number of the probe in the session, from 0.
        phase: 1 (GP1, top surface, always ``z-``) or 2 (GP2, any direction).
        point: expected surface point p_WT (m), shape (3,).
        direction: one of ``x+ x- y+ y- z-`` (the stylus motion).
        cloud_index: row of the raw cloud T0 this target came from (phase 2), else None.
        surface_std: standard deviation (m) of the expected surface point along the
            direction (GP1's predictive std, the cloud's spread), or None when unknown; it
            sets the approach's slow zone (:func:`hardprobe.probing.approach.slow_zone_mm`).
    """

    index: int
    phase: int
    point: np.ndarray
    direction: str
    cloud_index: int | None = None
    surface_std: float | None = None

    def __post_init__(self) -> None:
        if self.direction not in DIRECTION_NAMES:
            raise ValueError(f"unknown probe direction {self.direction!r}")
        if self.phase not in (1, 2):
            raise ValueError(f"phase must be 1 or 2, got {self.phase}")
        point = np.asarray(self.point, dtype=float).reshape(3)
        if not np.all(np.isfinite(point)):
            raise ValueError(f"target point must be finite, got {point}")
        object.__setattr__(self, "point", point)
        if self.surface_std is not None:
            std = float(self.surface_std)
            if not (math.isfinite(std) and std >= 0.0):
                raise ValueError(f"surface_std must be a finite std >= 0 (m), got {std}")
            object.__setattr__(self, "surface_std", std)


@dataclass(frozen=True)
class ProbeResult:
    """How one probe ended, with its raw force-displacement curve.

    Attributes:
        target: the target this result answers.
        status: ``ok``, ``overload``, ``no_contact``, ``unreachable``, ``timeout`` or a
            named fault.
        contact_point: the ball's surface point p_WC at the threshold crossing (m), or None.
        displacement_mm: press depth past the contact point at each sample (mm).
        force_n: tared force at each sample (N), same length as ``displacement_mm``.
        hardness_n_per_mm: least-squares slope of force over displacement, or NaN.
        fit_r2: coefficient of determination of that fit, or NaN.
        t_start, t_end: start and end of the probe (s, simulated or wall clock).
        extra: further keys written to the session log as they are (fits, phase times).
    """

    target: ProbeTarget
    status: str
    contact_point: np.ndarray | None = None
    displacement_mm: np.ndarray = field(default_factory=lambda: np.zeros(0))
    force_n: np.ndarray = field(default_factory=lambda: np.zeros(0))
    hardness_n_per_mm: float = math.nan
    fit_r2: float = math.nan
    t_start: float = math.nan
    t_end: float = math.nan
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        d = np.asarray(self.displacement_mm, dtype=float).reshape(-1)
        f = np.asarray(self.force_n, dtype=float).reshape(-1)
        if d.shape != f.shape:
            raise ValueError(
                f"curve lengths differ: {d.shape[0]} displacements, {f.shape[0]} forces"
            )
        object.__setattr__(self, "displacement_mm", d)
        object.__setattr__(self, "force_n", f)
        if self.contact_point is not None:
            object.__setattr__(
                self, "contact_point", np.asarray(self.contact_point, dtype=float).reshape(3)
            )

    @property
    def index(self) -> int:
        return self.target.index

    @property
    def usable(self) -> bool:
        """:func:`usable` of this result."""
        return usable(self.status, self.contact_point, self.hardness_n_per_mm)


#: The statuses whose curve measured the object (an overload pressed it, then stopped).
MEASURED_STATUSES: tuple[str, ...] = ("ok", "overload")


def usable(status: str, contact_point, hardness_n_per_mm: float | None) -> bool:
    """The one rule of which probe counts (the planner learns from it, the summary's median
    and ``compare`` use it): a measured status (:data:`MEASURED_STATUSES`), a finite contact
    point and a finite, positive hardness (a slope <= 0 is no hardness, e.g. a ball sliding
    off an edge). ``hardness_n_per_mm`` may be None (a log record's null)."""
    if status not in MEASURED_STATUSES or contact_point is None:
        return False
    point = np.asarray(contact_point, dtype=float).reshape(-1)
    if point.shape != (3,) or not np.all(np.isfinite(point)):
        return False
    k = math.nan if hardness_n_per_mm is None else float(hardness_n_per_mm)
    return math.isfinite(k) and k > 0.0
