"""Planning one probe before it moves: the standoff pose by IK, the probe line, the travel.

A target (point p_WT, direction u) is probed from the standoff point p_WS0 = p_WT -
``standoff_mm`` u, the stylus axis along u (docs/design.md §4). :func:`plan_probe`
solves the standoff by IK, plans the probe line as a joint-space spline (:func:`plan_line`:
the closed-form joints at knots along the line with the ball frame's rotation held, a cubic
through them, the ball centre's distance from the line checked at fine samples), up to the
approach limit plus the press depth or where the arm would first collide (e.g. the ball nears
the table), and plans a collision-checked joint-space travel to the standoff (one direct
leg, or one through the safe height above an end, when the stylus stays clear of the object's
box along it; else up, across and down through the safe height when the move is long). A line
too short to reach the target and press,
or no IK or travel, makes the probe unreachable; a shorter line shortens the approach for that
probe. When the nearest standoff solution has no usable line or travel, the next few
collision-free ones (other bracket rolls and arm branches) are tried.
"""

from __future__ import annotations

import dataclasses as dc
from collections.abc import Iterator

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from hardprobe.frames import BALL_RADIUS, direction_vector
from hardprobe.probing.motion import TravelPlan
from hardprobe.probing.protocol import ProbeProtocol
from hardprobe.probing.records import ProbeTarget
from hardprobe.systems.probe_ik import ProbeIk

#: Travel legs whose ball-centre end points are farther apart than this (m) go through the
#: safe height above the obstacle.
_FAR = 0.03
#: Knot spacing of the probe line's joint-space spline (m), halved while the ball leaves the
#: line by more than LINE_TOLERANCE, down to the last value.
_KNOT_STEPS = (0.004, 0.002, 0.001)
#: Largest distance (m) the spline's ball centre may leave the probe line.
LINE_TOLERANCE = 1e-6
#: Spacing of the spline's accuracy and collision checks along the line (m).
_LINE_CHECK_STEP = 0.00025
_COLLISION_CHECK_STEP = 0.001
#: Samples per travel segment checked for collisions before moving, and the most joint motion
#: (rad) between two of them.
_PATH_CHECKS = 20
_ARM_CHECK_RAD = 0.05
#: Largest joint motion (rad) between the samples of :func:`stylus_clear` (at the ball's
#: ~0.6 m from the shoulder, about 3 mm of ball travel).
_STYLUS_CHECK_RAD = 0.005
#: Parts of the stylus checked against the box: distances (m) back along the stylus axis from
#: the ball centre and the part's radius (m), from ``models/stylus.sdf``: the ball and the
#: 47.5 mm stem (1.5 mm radius; the ball's 2.5 mm taken for all), the load cell 50-70 mm back
#: (6 mm radius).
_STYLUS_PARTS = (
    (np.linspace(0.0, 0.05, 11), BALL_RADIUS),
    (np.linspace(0.05, 0.07, 5), 0.006),
)
#: Standoff solutions tried when the nearest has no usable line or travel.
_TRIES = 4


@dc.dataclass(frozen=True)
class ProbeLine:
    """The probe line in joint space: ``q(s)`` (rad) puts the ball centre at p_WS0 + s u for
    s in [0, ``reach``] (m), the ball frame's rotation held; ``error`` is the largest distance
    (m) of the ball centre from the line at the checked samples."""

    spline: PiecewisePolynomial
    reach: float
    error: float

    def q(self, s: float) -> np.ndarray | None:
        """Joints (rad) at s (m), or None outside [0, reach]."""
        if not -1e-12 <= s <= self.reach + 1e-12:
            return None
        return self.spline.value(min(max(s, 0.0), self.reach)).reshape(6)


@dc.dataclass(frozen=True)
class ProbePlan:
    """How a probe moves: from the standoff point p_WS0 (W, m) along u on ``line``, at most
    ``approach_limit`` (m) of ball travel before contact, reached by ``travel``."""

    p_WS0: np.ndarray
    line: ProbeLine
    travel: TravelPlan
    approach_limit: float


def standoff(protocol: ProbeProtocol, point, direction: str) -> tuple[np.ndarray, np.ndarray]:
    """(p_WS0, u): the ball centre's standoff point for a target at ``point`` (W, m) probed
    along ``direction``, and the direction's unit vector."""
    u = direction_vector(direction)
    return np.asarray(point, dtype=float) - 1e-3 * protocol.standoff_mm * u, u


def approach_limit(protocol: ProbeProtocol) -> float:
    """Farthest ball-centre travel from the standoff before contact (m): the travel limit past
    the expected surface."""
    return 1e-3 * (protocol.standoff_mm + protocol.travel_limit_mm) - BALL_RADIUS


def plan_probe(
    ik: ProbeIk, protocol: ProbeProtocol, q_start, target: ProbeTarget
) -> ProbePlan | str:
    """The plan of ``target`` from the joints ``q_start`` (rad), or why it is unreachable."""
    p_WS0, u = standoff(protocol, target.point, target.direction)
    q_goal = ik.solve(p_WS0, u, q_start)
    if q_goal is None:
        return "no IK solution at the standoff"
    plan = _plan_from(ik, protocol, q_start, q_goal, p_WS0, u)
    if not isinstance(plan, str):
        return plan
    others = [q for q in ik.solutions(p_WS0, u, q_start) if np.max(np.abs(q - q_goal)) > 1e-3]
    for q in others[: _TRIES - 1]:
        other = _plan_from(ik, protocol, q_start, q, p_WS0, u)
        if not isinstance(other, str):
            return other
    return plan


def _plan_from(ik: ProbeIk, protocol: ProbeProtocol, q_start, q_goal, p_WS0, u) -> ProbePlan | str:
    """The plan through the standoff joints ``q_goal`` (rad), or why it is unusable."""
    press = 1e-3 * protocol.press_depth_mm
    line = plan_line(ik, protocol, q_goal, p_WS0, u)
    if line is None or line.reach < 1e-3 * protocol.standoff_mm - BALL_RADIUS + press:
        return "the probe line leaves the workspace"
    travel = plan_travel(ik, protocol, q_start, q_goal, p_WS0, u)
    if travel is None:
        return "no collision-free travel to the standoff"
    return ProbePlan(p_WS0, line, travel, min(approach_limit(protocol), line.reach - press))


def plan_line(ik: ProbeIk, protocol: ProbeProtocol, q_goal, p_WS0, u) -> ProbeLine | None:
    """The probe line's joint-space spline from the standoff joints ``q_goal`` (rad), up to
    the approach limit plus the press depth, cut at the first sample where the arm is not
    collision-free (the ball stays ``clearance`` from the table: a cloud point a few mm below
    the true top would otherwise take the whole line into the table); None when the spline
    cannot follow the line within LINE_TOLERANCE."""
    length = approach_limit(protocol) + 1e-3 * protocol.press_depth_mm
    for step in _KNOT_STEPS:
        knots = np.append(np.arange(0.0, length, step), length)
        q = ik.line(q_goal, p_WS0, u, knots)
        if len(q) < 4:
            return None
        knots = knots[: len(q)]
        spline = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(knots, q.T, False)
        samples = np.arange(0.0, knots[-1], _LINE_CHECK_STEP)
        error = max(
            np.linalg.norm(
                ik.ball_pose_closed_form(spline.value(s).reshape(6))[:3, 3] - (p_WS0 + s * u)
            )
            for s in samples
        )
        if error <= LINE_TOLERANCE:
            break
    else:
        return None
    reach = 0.0
    for s in np.append(np.arange(0.0, knots[-1], _COLLISION_CHECK_STEP), knots[-1]):
        if not ik.collision_free(spline.value(s).reshape(6)):
            break
        reach = float(s)
    return ProbeLine(spline, reach, float(error))


def plan_travel(
    ik: ProbeIk, protocol: ProbeProtocol, q_start, q_goal, p_WS0, u
) -> TravelPlan | None:
    """Joint-space travel from ``q_start`` to ``q_goal`` (rad); None when no candidate is
    collision-free at its checked samples.

    The candidates, shortest first: one direct leg; when the ball moves farther than 3 cm, one
    leg to the safe height above the goal's standoff then down, or up from the start's first;
    each taken only when the stylus stays clear of the obstacle box along it
    (:func:`stylus_clear`). The last resort, as before the direct legs: up to the safe height
    above the start, across, down to the standoff. The direct leg is the shortest (a leg's time
    grows concavely with its largest joint move), so the safe-height IK is solved only when the
    direct leg is not clear."""
    q_start = np.asarray(q_start, dtype=float).copy()
    q_goal = np.asarray(q_goal, dtype=float)
    speed, accel = protocol.joint_speed_rad_s, protocol.joint_accel_rad_s2
    direct = TravelPlan.through([q_start, q_goal], speed, accel)
    if stylus_clear(ik, direct) and _arm_clear(ik, direct):
        return direct
    via: list[np.ndarray] = []
    X_start = ik.ball_pose(q_start)
    p_start = X_start.translation()
    if np.linalg.norm(p_start - p_WS0) > _FAR:
        z_safe = max(p_start[2], p_WS0[2]) + protocol.safe_clearance_m
        if ik.obstacle_aabb is not None:
            z_safe = max(z_safe, ik.obstacle_aabb[1][2] + protocol.safe_clearance_m)
        axis_start = X_start.rotation().matrix()[:, 2]
        for point, axis, seed in (
            (np.array([p_start[0], p_start[1], z_safe]), axis_start, q_start),
            (np.array([p_WS0[0], p_WS0[1], z_safe]), u, q_goal),
        ):
            q_via = ik.solve(point, axis, seed)
            if q_via is not None:
                via.append(q_via)
    candidates = [TravelPlan.through([q_start, q, q_goal], speed, accel) for q in via]
    for plan in sorted(candidates, key=lambda p: p.duration):
        if stylus_clear(ik, plan) and _arm_clear(ik, plan):
            return plan
    plan = TravelPlan.through([q_start, *via, q_goal], speed, accel)
    return plan if _arm_clear(ik, plan) else None


def _leg_samples(plan: TravelPlan, step: float, least: int = 2) -> Iterator[np.ndarray]:
    """Joint positions (n, 6, rad) along each leg of ``plan`` (a straight line in joint space),
    at most ``step`` rad of joint motion apart, at least ``least`` per leg."""
    for a, b in zip(plan.waypoints[:-1], plan.waypoints[1:], strict=True):
        n = max(least, int(np.ceil(np.max(np.abs(b - a)) / step)) + 1)
        yield a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)


def _arm_clear(ik: ProbeIk, plan: TravelPlan) -> bool:
    """True when the arm's links are collision-free at :data:`_PATH_CHECKS` samples a leg, at
    most :data:`_ARM_CHECK_RAD` of joint motion apart."""
    return all(
        ik.collision_free(q)
        for leg in _leg_samples(plan, _ARM_CHECK_RAD, _PATH_CHECKS)
        for q in leg
    )


def stylus_clear(ik: ProbeIk, plan: TravelPlan) -> bool:
    """True when, at samples of each leg at most :data:`_STYLUS_CHECK_RAD` of joint motion
    apart, the stylus keeps the IK's clearance from the obstacle box (W): the ball and stem and
    the load cell behind them (:data:`_STYLUS_PARTS`), each by its radius. The IK's own
    collision check exempts the stylus from the box (it must reach into it to touch); a travel
    that does not rise above the box needs this check instead. Without a box, True."""
    if ik.obstacle_aabb is None:
        return True
    lo, hi = (np.asarray(v, dtype=float) for v in ik.obstacle_aabb)
    for leg in _leg_samples(plan, _STYLUS_CHECK_RAD):
        X = ik.ball_pose_closed_form(leg)
        for back, radius in _STYLUS_PARTS:
            p = X[:, None, :3, 3] - back[None, :, None] * X[:, None, :3, 2]
            gap = np.linalg.norm(np.maximum(np.maximum(lo - p, p - hi), 0.0), axis=-1)
            if np.any(gap < radius + ik.clearance):
                return False
    return True
