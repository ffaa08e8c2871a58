"""The approach-press-retract protocol's numbers (docs/design.md §4; paper Sec. III-A).

One dataclass (loaded from a session spec with ``yaml_load_typed``, so not frozen: treat it
as a value) shared by the probe controller (simulated and real cell) and the ideal
probe, so both evaluate exactly the same protocol. Lengths in mm, forces in N, times in s,
speeds in mm/s unless a name says otherwise.
"""

import math
from dataclasses import dataclass, fields

from hardprobe.frames import BALL_RADIUS


@dataclass
class ProbeProtocol:
    """Approach, contact, press and limits of one probe.

    Geometry along the probe line: the ball centre starts ``standoff_mm`` back from the target
    point; it moves at the travel-side ``fast_speed_mm_s`` until the ball's surface is the slow
    zone's length from the expected surface, then at ``approach_speed_mm_s``. The slow zone is
    ``approach_sigmas`` stds of the target's expected surface plus ``approach_margin_mm``, at
    least ``approach_min_mm`` (:func:`hardprobe.probing.approach.slow_zone_mm`), or
    ``approach_distance_mm`` for a target without a std.
    Contact is a tared force above ``contact_threshold_n`` on ``debounce_samples`` consecutive
    readings. The press then goes ``press_depth_mm`` further in ``press_step_mm`` steps, each
    held until the force settles (two consecutive ``settle_window`` means differ by less than
    ``settle_tolerance_n`` + ``settle_relative`` * force, at least ``settle_min_s`` and at most
    ``settle_max_s`` after the step), giving ``n_samples`` (force, displacement) samples with
    the contact sample. Limits: ``force_limit_n`` stops the press and retracts (``overload``);
    no contact within ``travel_limit_mm`` past the expected surface retracts (``no_contact``);
    a probe longer than ``timeout_s`` ends ``timeout``. Motion along the line speeds up and
    slows down at ``line_accel_mm_s2`` (the stylus's own inertia would otherwise read as
    force: 10 g at a 20 mm/s step in 1 ms is 0.2 N; at 500 mm/s^2 it is 0.005 N), the press
    steps at ``press_accel_mm_s2`` (in contact, each sample taken once the step has stopped and
    the force settled); stops at contact, overload and the start of the retract use
    ``stop_accel_mm_s2``.

    Speeds (issue 13), within the UR5e's published limits (180 deg/s = pi rad/s per joint,
    1 m/s TCP): travel at 3 rad/s, press steps at 16 mm/s and 1000 mm/s^2 (a 0.4 mm step in
    40 ms), the retract at 100 mm/s; the tare starts 0.05 s after the arm is still. The approach
    keeps 5 mm/s over its slow zone: the stop at contact must end within 0.1 mm of the crossing.
    The travel accelerates at 6 rad/s^2: the controller tares only once the arm is still (every
    joint under 0.01 rad/s for 5 periods); without that check the arm still vibrated after
    arriving and the tared force read a contact at the standoff of a lateral probe (measured in
    the sim), so 3 rad/s^2 was kept before. Measured with ``python -m benchmarks.speed``
    against the earlier 4 mm/s press, 20 mm/s retract, 2 rad/s travel and 100 mm/s^2 line
    acceleration (README, "Speed").
    """

    contact_threshold_n: float = 0.02
    debounce_samples: int = 3
    press_depth_mm: float = 4.0
    press_step_mm: float = 0.4
    press_speed_mm_s: float = 16.0
    settle_window: int = 10
    settle_tolerance_n: float = 0.004
    settle_relative: float = 0.005
    settle_min_s: float = 0.04
    settle_max_s: float = 1.0
    force_limit_n: float = 8.0
    travel_limit_mm: float = 15.0
    standoff_mm: float = 15.0
    approach_speed_mm_s: float = 5.0
    approach_distance_mm: float = 10.0
    approach_sigmas: float = 3.0
    approach_margin_mm: float = 1.0
    approach_min_mm: float = 2.0
    fast_speed_mm_s: float = 50.0
    retract_speed_mm_s: float = 100.0
    line_accel_mm_s2: float = 500.0
    press_accel_mm_s2: float = 1000.0
    stop_accel_mm_s2: float = 1000.0
    timeout_s: float = 30.0
    tare_samples: int = 25
    tare_settle_s: float = 0.05
    min_fit_samples: int = 3
    safe_clearance_m: float = 0.08
    joint_speed_rad_s: float = 3.0
    joint_accel_rad_s2: float = 6.0

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raises ValueError for a field out of range (``yaml_load_typed`` skips
        ``__post_init__``, so a loaded protocol is validated by its loader)."""
        for f in fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"ProbeProtocol.{f.name} must be a positive number, got {value!r}")
        for name in ("debounce_samples", "settle_window", "tare_samples", "min_fit_samples"):
            if int(getattr(self, name)) != getattr(self, name):
                raise ValueError(f"ProbeProtocol.{name} must be an integer")
        steps = self.press_depth_mm / self.press_step_mm
        if abs(steps - round(steps)) > 1e-9:
            raise ValueError(
                f"press_depth_mm ({self.press_depth_mm}) must be a whole number of "
                f"press_step_mm ({self.press_step_mm})"
            )
        for name in ("approach_distance_mm", "approach_min_mm"):
            if getattr(self, name) > self.standoff_mm:
                raise ValueError(f"{name} must not exceed standoff_mm")

    @property
    def n_steps(self) -> int:
        """Press steps after the contact sample (10 for 4.0 mm in 0.4 mm)."""
        return round(self.press_depth_mm / self.press_step_mm)

    @property
    def edge_inset_m(self) -> float:
        """Distance (m) a target keeps from the edges of its face: the ball's radius plus the
        press depth; nearer an edge the press measures the edge, not the material."""
        return BALL_RADIUS + 1e-3 * self.press_depth_mm

    @property
    def n_samples(self) -> int:
        """Samples of a complete press, the contact sample included (11)."""
        return self.n_steps + 1
