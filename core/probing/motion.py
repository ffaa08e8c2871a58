"""Motion profiles of a probe, Drake-free: joint-space travel and motion along the probe line.

Travel is rest-to-rest through waypoints, each leg a synchronised trapezoid (every joint
reaches its goal together, the largest joint move sets the time) within a joint speed (rad/s)
and acceleration (rad/s^2). Along the probe line the ball centre's distance ``s`` (m) from the
standoff point moves one controller period ``dt`` (s) at a time with :func:`line_step` (speed
up or slow down at ``accel`` m/s^2, stop at a goal) or :func:`brake` (docs/design.md
section 4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


def trapezoid_duration(distance: float, speed: float, accel: float) -> float:
    """Time (s) of a rest-to-rest move of ``distance`` with the given speed and accel."""
    if distance <= 0:
        return 0.0
    if speed * speed / accel >= distance:
        return 2.0 * math.sqrt(distance / accel)
    return distance / speed + speed / accel


def trapezoid(t: float, distance: float, speed: float, accel: float) -> float:
    """Fraction in [0, 1] of a rest-to-rest trapezoidal move of ``distance`` done at t."""
    total = trapezoid_duration(distance, speed, accel)
    if distance <= 0 or t >= total:
        return 1.0
    peak = min(speed, math.sqrt(distance * accel))
    t_a = peak / accel
    if t < t_a:
        done = 0.5 * accel * t * t
    elif t < total - t_a:
        done = 0.5 * accel * t_a * t_a + peak * (t - t_a)
    else:
        remaining = total - t
        done = distance - 0.5 * accel * remaining * remaining
    return done / distance


def _leg_distances(waypoints) -> tuple[float, ...]:
    """The largest joint move (rad) of each leg between consecutive ``waypoints``."""
    return tuple(
        float(np.max(np.abs(b - a))) for a, b in zip(waypoints[:-1], waypoints[1:], strict=True)
    )


@dataclass(frozen=True)
class TravelPlan:
    """Rest-to-rest joint-space legs through ``waypoints`` (rad) with their durations (s)."""

    waypoints: tuple[np.ndarray, ...]
    durations: tuple[float, ...]
    speed: float
    accel: float
    #: Each leg's largest joint move (rad), derived from the waypoints.
    distances: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "distances", _leg_distances(self.waypoints))

    @classmethod
    def through(cls, waypoints, speed: float, accel: float) -> TravelPlan:
        """The plan through ``waypoints`` (rad), each leg timed by its largest joint move."""
        waypoints = tuple(np.asarray(q, dtype=float) for q in waypoints)
        durations = tuple(trapezoid_duration(d, speed, accel) for d in _leg_distances(waypoints))
        return cls(waypoints, durations, speed, accel)

    @property
    def duration(self) -> float:
        return float(sum(self.durations))

    def position(self, t: float) -> np.ndarray:
        """Joint positions t seconds after the start (clamped to the ends)."""
        for start, end, duration, distance in zip(
            self.waypoints[:-1], self.waypoints[1:], self.durations, self.distances, strict=True
        ):
            if t <= duration:
                return start + (end - start) * trapezoid(t, distance, self.speed, self.accel)
            t -= duration
        return self.waypoints[-1].copy()


def line_step(
    s: float, v: float, goal: float, speed: float, accel: float, dt: float
) -> tuple[float, float]:
    """One period of motion along the probe line towards ``goal`` (m): the speed (m/s) changes
    by at most ``accel`` * dt and never exceeds ``speed`` nor what still allows a stop at the
    goal; reaching or passing the goal stops there. Returns the new (s, v)."""
    remaining = goal - s
    if remaining == 0.0 and v == 0.0:
        return s, 0.0
    # Fastest speed from which steps of accel * dt less per period still stop by the goal.
    step = accel * dt
    stoppable = 0.5 * step * (math.sqrt(1.0 + 8.0 * abs(remaining) / (step * dt)) - 1.0)
    wanted = math.copysign(min(speed, stoppable), remaining)
    v = v + min(max(wanted - v, -step), step)
    s_new = s + v * dt
    if (goal - s_new) * remaining <= 0.0:
        return goal, 0.0
    return s_new, v


def brake(s: float, v: float, accel: float, dt: float) -> tuple[float, float]:
    """One period of stopping from speed v (m/s) at deceleration ``accel``."""
    v = v - math.copysign(min(abs(v), accel * dt), v)
    return s + v * dt, v
