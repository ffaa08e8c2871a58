"""The probe controller: travel -> tare -> approach -> press -> retract, as one LeafSystem.

Inputs ``ur5e.position_measured`` (6, rad), ``stylus.force`` (1, N, compressive along the
stylus axis) and ``target`` (abstract ``ProbeTarget | None``); outputs ``ur5e.position`` (6,
rad, the command), ``probe_result`` (abstract ``ProbeResult | None``: the last finished probe,
held until the next ends) and ``status`` (abstract :class:`ControllerStatus`). It uses no
sim-only port, so it runs unchanged against the hardware station (DESIGN.md 3).

The IK keeps the arm's links clear of the table and of the object's bounding box (W, m; see
:mod:`hardprobe.systems.probe_ik`). The box comes from the optional abstract input
``object_cloud`` (anything with ``.points``, e.g. the camera system's T0), read when a probe
starts and kept in the state for that probe; without it, the constructor's ``obstacle_aabb``.

Protocol (DESIGN.md 4, :class:`hardprobe.probing.protocol.ProbeProtocol`): a new target (an
``index`` different from the last handled one) is solved by IK for the standoff pose (ball
centre ``standoff_mm`` back from the target, stylus axis along the direction); the probe line
up to the travel limit plus the press depth is tracked by differential IK, and it ends where the
arm would first collide (the ball nears the table): a line too short to reach the target and
press ends ``unreachable`` at once, without moving, and a shorter one shortens the approach's
travel limit for that probe. Otherwise: travel in joint space
(rest-to-rest, synchronised trapezoids within the joint speed and acceleration of the
protocol, through safe-height waypoints when the move is long); tare the force at the
standoff; approach along the line (fast, then ``approach_speed_mm_s`` over the last
``approach_distance_mm``) until the tared force exceeds the threshold on
``debounce_samples`` consecutive readings; record the contact point p_WC = ball centre + R u
at the first of those readings; hold, take the contact sample, then press ``n_steps`` steps
of ``press_step_mm`` relative to the contact, each held until the force settles; retract to
the standoff and publish the result. Displacements are the ball centre's travel along u since
the contact, from the *measured* joint positions by forward kinematics (mm). Limits end a
probe ``overload`` (retract at once), ``no_contact`` or ``timeout``.

Details: the debounce and the tare count controller periods (one force reading each); line
motions ramp at ``line_accel_mm_s2`` so the stylus's inertia does not read as force; the
travel path is checked for collisions at samples before moving (else ``unreachable``). The
controller runs at ``scenario.arm.command_period``, the period the station's command
interpolator differentiates at: 2 ms commands into a 1 ms interpolator made a 500 Hz ripple
that read as a -0.02 N offset while moving and raised the hardness 6-7 % (measured).

All state lives in one abstract state value (:class:`ControllerState`), replaced in a periodic
unrestricted update; every commanded joint step is clipped to the UR5e's velocity limit
(pi rad/s) times the period.
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RotationMatrix
from pydrake.systems.framework import BasicVector, LeafSystem

from hardprobe.frames import BALL_RADIUS, direction_vector
from hardprobe.probing.hardness import CONTACT_LAW_EXPONENT, contact_penetration_mm, fit_curve
from hardprobe.probing.protocol import ProbeProtocol
from hardprobe.probing.records import ProbeResult, ProbeTarget
from hardprobe.station.scenario import Scenario
from hardprobe.systems.probe_ik import ProbeIk

#: Modes of the state machine, in probe order.
MODES: tuple[str, ...] = ("idle", "travel", "tare", "approach", "settle", "press", "retract")

#: Travel legs whose ball-centre end points are farther apart than this (m) go through the
#: safe height above the obstacle.
_FAR = 0.03
#: Travel ends when every joint is within this of its goal (rad) after the planned time, or
#: this much later (s) at the latest.
_ARRIVED_RAD = 2e-3
_ARRIVAL_GRACE_S = 1.0
#: Spacing of the differential-IK check along the probe line before a probe (m).
_LINE_CHECK_STEP = 0.001
#: Samples per travel segment checked for collisions before moving.
_PATH_CHECKS = 20
#: Phase names of the result's times (``extra["time_<phase>_s"]``): holding for a sample
#: counts as pressing.
_PHASE_OF_MODE = {"settle": "press"}


@dc.dataclass(frozen=True)
class ControllerStatus:
    """What the controller is doing, for display: its mode (one of MODES) and the current
    target's index."""

    mode: str
    target_index: int | None

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"unknown controller mode {self.mode!r}; expected one of {MODES}")


@dc.dataclass(frozen=True)
class TravelPlan:
    """Rest-to-rest joint-space legs through ``waypoints`` (rad) with their durations (s)."""

    waypoints: tuple[np.ndarray, ...]
    durations: tuple[float, ...]
    speed: float
    accel: float

    @property
    def duration(self) -> float:
        return float(sum(self.durations))

    def position(self, t: float) -> np.ndarray:
        """Joint positions t seconds after the start (clamped to the ends)."""
        for start, end, duration in zip(
            self.waypoints[:-1], self.waypoints[1:], self.durations, strict=True
        ):
            if t <= duration:
                return start + (end - start) * _trapezoid(
                    t, np.max(np.abs(end - start)), self.speed, self.accel
                )
            t -= duration
        return self.waypoints[-1].copy()


def _trapezoid_duration(distance: float, speed: float, accel: float) -> float:
    """Time (s) of a rest-to-rest move of ``distance`` with the given speed and accel."""
    if distance <= 0:
        return 0.0
    if speed * speed / accel >= distance:
        return 2.0 * math.sqrt(distance / accel)
    return distance / speed + speed / accel


def _trapezoid(t: float, distance: float, speed: float, accel: float) -> float:
    """Fraction in [0, 1] of a rest-to-rest trapezoidal move of ``distance`` done at t."""
    total = _trapezoid_duration(distance, speed, accel)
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
    v = v + float(np.clip(wanted - v, -accel * dt, accel * dt))
    s_new = s + v * dt
    if (goal - s_new) * remaining <= 0.0:
        return goal, 0.0
    return s_new, v


def brake(s: float, v: float, accel: float, dt: float) -> tuple[float, float]:
    """One period of stopping from speed v (m/s) at deceleration ``accel``."""
    v = v - math.copysign(min(abs(v), accel * dt), v)
    return s + v * dt, v


@dc.dataclass(frozen=True)
class ControllerState:
    """Everything the controller remembers (the abstract state). Lengths along the probe
    line ``s`` are the ball centre's distance from the standoff point p_WS0 along u (m)."""

    mode: str = "idle"
    q_cmd: np.ndarray = dc.field(default_factory=lambda: np.zeros(6))
    last_index: int | None = None
    target: ProbeTarget | None = None
    t_start: float = 0.0
    t_mode: float = 0.0
    phase_times: tuple[tuple[str, float], ...] = ()
    travel: TravelPlan | None = None
    p_WS0: np.ndarray | None = None
    R_WB: RotationMatrix | None = None
    s_cmd: float = 0.0
    v_cmd: float = 0.0
    tare: float = 0.0
    buffer: tuple[float, ...] = ()
    above: int = 0
    crossing: np.ndarray | None = None
    contact: np.ndarray | None = None
    step: int = 0
    samples_d: tuple[float, ...] = ()
    samples_f: tuple[float, ...] = ()
    unsettled: int = 0
    force_max: float = 0.0
    ending: str = ""
    result: ProbeResult | None = None
    obstacle: tuple | None = None
    approach_limit: float = 0.0

    def __deepcopy__(self, memo) -> ControllerState:
        """Shared, not copied: the controller never changes a state (or its arrays) in place,
        it replaces it, so Drake's per-update clone of the abstract state can be free (a real
        deep copy cost ~20 % of the simulation's wall time)."""
        return self


def _aabb_key(aabb) -> tuple | None:
    """A bounding box (min, max) as a hashable key, rounded to 0.1 mm."""
    if aabb is None:
        return None
    lo, hi = (np.round(np.asarray(v, dtype=float).reshape(3), 4) for v in aabb)
    return (tuple(lo.tolist()), tuple(hi.tolist()))


class ProbeController(LeafSystem):
    """Approach-press-retract probe controller (see the module docstring).

    Args:
        scenario: the cell (arm base pose, start configuration).
        protocol: the probe protocol's numbers.
        obstacle_aabb: (min, max) of the object's cloud bounding box in W (m), or None.
        period: update period (s); default ``scenario.arm.command_period``, the rate the
            station expects commands at.

    The penetration at the contact threshold (``extra["penetration_mm"]``) is estimated with
    the contact law of the scenario's driver (:data:`CONTACT_LAW_EXPONENT`).
    """

    def __init__(
        self,
        scenario: Scenario,
        protocol: ProbeProtocol | None = None,
        obstacle_aabb=None,
        period: float | None = None,
    ) -> None:
        super().__init__()
        if period is None:
            period = scenario.arm.command_period
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"period must be a positive number of seconds, got {period}")
        self._protocol = protocol if protocol is not None else ProbeProtocol()
        self._scenario = scenario
        self._contact_exponent = CONTACT_LAW_EXPONENT[scenario.driver]
        self._iks: dict[tuple | None, ProbeIk] = {}
        self._default_obstacle = _aabb_key(obstacle_aabb)
        self._ik = self._ik_for(self._default_obstacle)
        self._period = float(period)
        self._max_step = self._ik.v_max * self._period
        q0 = np.asarray(scenario.arm.initial_q, dtype=float)
        self._q_in = self.DeclareVectorInputPort("ur5e.position_measured", 6)
        self._force_in = self.DeclareVectorInputPort("stylus.force", 1)
        self._target_in = self.DeclareAbstractInputPort("target", AbstractValue.Make(None))
        self._cloud_in = self.DeclareAbstractInputPort("object_cloud", AbstractValue.Make(None))
        self._state = self.DeclareAbstractState(AbstractValue.Make(ControllerState(q_cmd=q0)))
        # Outputs read only the state: no direct feedthrough, so a station whose outputs
        # conservatively depend on ``ur5e.position`` (the hardware one) closes no algebraic loop.
        on_state = {self.abstract_state_ticket(self._state)}
        self.DeclareVectorOutputPort("ur5e.position", 6, self._output_q, on_state)
        self.DeclareAbstractOutputPort(
            "probe_result", lambda: AbstractValue.Make(None), self._output_result, on_state
        )
        self.DeclareAbstractOutputPort(
            "status",
            lambda: AbstractValue.Make(ControllerStatus("idle", None)),
            self._output_status,
            on_state,
        )
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialize)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._period, 0.0, self._update)

    @property
    def protocol(self) -> ProbeProtocol:
        return self._protocol

    @property
    def ik(self) -> ProbeIk:
        """The controller's IK for the constructor's obstacle box (its own plant: table, arm,
        stylus, obstacle box)."""
        return self._ik

    def _ik_for(self, obstacle: tuple | None) -> ProbeIk:
        """The IK with ``obstacle`` as its box: a cache keyed by the box (pure in the box)."""
        if obstacle not in self._iks:
            self._iks[obstacle] = ProbeIk(self._scenario, obstacle)
        return self._iks[obstacle]

    def _obstacle(self, context) -> tuple | None:
        """The object's bounding box from the ``object_cloud`` input, else the default."""
        if self._cloud_in.HasValue(context):
            cloud = self._cloud_in.Eval(context)
            points = getattr(cloud, "points", None)
            if points is not None and len(points):
                points = np.asarray(points, dtype=float)
                return _aabb_key((points.min(axis=0), points.max(axis=0)))
        return self._default_obstacle

    # ----------------------------------------------------------------- outputs
    def _read(self, context) -> ControllerState:
        return context.get_abstract_state(self._state).get_value()

    def _output_q(self, context, output: BasicVector) -> None:
        output.SetFromVector(self._read(context).q_cmd)

    def _output_result(self, context, output) -> None:
        output.set_value(self._read(context).result)

    def _output_status(self, context, output) -> None:
        state = self._read(context)
        index = state.target.index if state.target is not None else None
        output.set_value(ControllerStatus(state.mode, index))

    # ----------------------------------------------------------------- updates
    def _initialize(self, context, state) -> None:
        q = np.asarray(self._q_in.Eval(context), dtype=float).copy()
        new = dc.replace(self._read(context), q_cmd=q)
        state.get_mutable_abstract_state(self._state).set_value(new)

    def _update(self, context, state) -> None:
        old = self._read(context)
        t = context.get_time()
        q_meas = np.asarray(self._q_in.Eval(context), dtype=float)
        force = float(self._force_in.Eval(context)[0])
        target = self._target_in.Eval(context)
        new = self._step(old, t, q_meas, force, target, context)
        q_cmd = old.q_cmd + np.clip(new.q_cmd - old.q_cmd, -self._max_step, self._max_step)
        new = dc.replace(new, q_cmd=q_cmd)
        state.get_mutable_abstract_state(self._state).set_value(new)

    def _step(self, s: ControllerState, t, q_meas, force, target, context) -> ControllerState:
        p = self._protocol
        if s.mode == "idle":
            if target is not None and target.index != s.last_index:
                return self._start(s, t, q_meas, target, self._obstacle(context))
            return s
        if t - s.t_start > p.timeout_s and not s.ending:
            if s.mode in ("travel", "tare"):
                return self._finish(dc.replace(s, ending="timeout", q_cmd=q_meas.copy()), t)
            s = self._enter(dc.replace(s, ending="timeout"), "retract", t)
        tared = force - s.tare
        if s.mode in ("approach", "settle", "press"):
            s = dc.replace(s, force_max=max(s.force_max, tared))
            if tared > p.force_limit_n:
                return self._enter(dc.replace(s, ending="overload"), "retract", t)
        handler = {
            "travel": self._travel,
            "tare": self._tare,
            "approach": self._approach,
            "settle": self._settle,
            "press": self._press,
            "retract": self._retract,
        }[s.mode]
        return handler(s, t, q_meas, tared if s.mode != "tare" else force)

    def _enter(self, s: ControllerState, mode: str, t: float) -> ControllerState:
        """Switches mode, booking the time spent in the previous one."""
        times = (*s.phase_times, (s.mode, t - s.t_mode))
        return dc.replace(s, mode=mode, t_mode=t, phase_times=times, buffer=())

    # ----------------------------------------------------------------- planning
    def _start(
        self, s: ControllerState, t, q_meas, target: ProbeTarget, obstacle: tuple | None
    ) -> ControllerState:
        p = self._protocol
        u = direction_vector(target.direction)
        p_WS0 = target.point - 1e-3 * p.standoff_mm * u
        fresh = ControllerState(
            mode="idle",
            q_cmd=s.q_cmd,
            last_index=s.last_index,
            target=target,
            t_start=t,
            t_mode=t,
            result=s.result,
            obstacle=obstacle,
        )
        ik = self._ik_for(obstacle)
        q_goal = ik.solve(p_WS0, u, q_meas)
        if q_goal is None:
            return self._unreachable(fresh, t, "no IK solution at the standoff")
        R_WB = ik.ball_pose(q_goal).rotation()
        reach = self._line_reach(ik, q_goal, p_WS0, u, R_WB)
        press = 1e-3 * p.press_depth_mm
        if reach < 1e-3 * p.standoff_mm - BALL_RADIUS + press:
            return self._unreachable(fresh, t, "the probe line leaves the workspace")
        travel = self._plan_travel(ik, q_meas, q_goal, p_WS0, u)
        if travel is None:
            return self._unreachable(fresh, t, "no collision-free travel to the standoff")
        approach_limit = min(self._approach_limit(), reach - press)
        return dc.replace(
            fresh,
            mode="travel",
            travel=travel,
            p_WS0=p_WS0,
            R_WB=R_WB,
            approach_limit=approach_limit,
        )

    def _approach_limit(self) -> float:
        """Farthest ball-centre travel from the standoff before contact (m): the travel limit
        past the expected surface."""
        p = self._protocol
        return 1e-3 * (p.standoff_mm + p.travel_limit_mm) - BALL_RADIUS

    def _line_reach(self, ik: ProbeIk, q_goal, p_WS0, u, R_WB) -> float:
        """How far (m) the ball centre can go along the probe line, up to the approach limit
        plus the press depth, with the arm tracking it collision-free (the ball stays
        ``clearance`` from the table: a cloud point a few mm below the true top would
        otherwise take the whole line into the table)."""
        q, reach = q_goal, 0.0
        line = self._approach_limit() + 1e-3 * self._protocol.press_depth_mm
        for s in np.arange(0.0, line + _LINE_CHECK_STEP, _LINE_CHECK_STEP):
            q_next = ik.track(q, p_WS0 + s * u, R_WB)
            if q_next is None or np.any(np.abs(q_next - q) > 0.2):
                break
            if not ik.collision_free(q_next):
                break
            q, reach = q_next, min(s, line)
        return reach

    def _plan_travel(self, ik: ProbeIk, q_start, q_goal, p_WS0, u) -> TravelPlan | None:
        p = self._protocol
        waypoints = [np.asarray(q_start, dtype=float).copy()]
        X_start = ik.ball_pose(q_start)
        p_start = X_start.translation()
        if np.linalg.norm(p_start - p_WS0) > _FAR:
            z_safe = max(p_start[2], p_WS0[2]) + p.safe_clearance_m
            if ik.obstacle_aabb is not None:
                z_safe = max(z_safe, ik.obstacle_aabb[1][2] + p.safe_clearance_m)
            axis_start = X_start.rotation().matrix()[:, 2]
            for point, axis, seed in (
                (np.array([p_start[0], p_start[1], z_safe]), axis_start, q_start),
                (np.array([p_WS0[0], p_WS0[1], z_safe]), u, q_goal),
            ):
                q_via = ik.solve(point, axis, seed, seeds=(seed,))
                if q_via is not None:
                    waypoints.append(q_via)
        waypoints.append(np.asarray(q_goal, dtype=float))
        speed, accel = p.joint_speed_rad_s, p.joint_accel_rad_s2
        durations = tuple(
            _trapezoid_duration(float(np.max(np.abs(b - a))), speed, accel)
            for a, b in zip(waypoints[:-1], waypoints[1:], strict=True)
        )
        plan = TravelPlan(tuple(waypoints), durations, speed, accel)
        for t in np.linspace(0.0, plan.duration, _PATH_CHECKS * len(durations)):
            if not ik.collision_free(plan.position(t)):
                return None
        return plan

    # ----------------------------------------------------------------- modes
    def _travel(self, s: ControllerState, t, q_meas, _force) -> ControllerState:
        elapsed = t - s.t_mode
        q_cmd = s.travel.position(elapsed)
        arrived = np.max(np.abs(q_meas - s.travel.waypoints[-1])) < _ARRIVED_RAD
        if elapsed >= s.travel.duration and (
            arrived or elapsed >= s.travel.duration + _ARRIVAL_GRACE_S
        ):
            return self._enter(dc.replace(s, q_cmd=q_cmd, s_cmd=0.0, v_cmd=0.0), "tare", t)
        return dc.replace(s, q_cmd=q_cmd)

    def _tare(self, s: ControllerState, t, _q_meas, raw_force) -> ControllerState:
        p = self._protocol
        if t - s.t_mode < p.tare_settle_s:
            return s
        buffer = (*s.buffer, raw_force)
        if len(buffer) < p.tare_samples:
            return dc.replace(s, buffer=buffer)
        return self._enter(dc.replace(s, tare=float(np.mean(buffer))), "approach", t)

    def _approach(self, s: ControllerState, t, q_meas, force) -> ControllerState:
        p = self._protocol
        u = direction_vector(s.target.direction)
        if force > p.contact_threshold_n:
            crossing = s.crossing if s.above > 0 else self._ik_for(s.obstacle).ball_center(q_meas)
            s = dc.replace(s, above=s.above + 1, crossing=crossing)
            if s.above >= p.debounce_samples:
                contact = s.crossing + BALL_RADIUS * u
                return self._enter(dc.replace(s, step=0, contact=contact), "settle", t)
        else:
            s = dc.replace(s, above=0, crossing=None)
        slow_from = 1e-3 * (p.standoff_mm - p.approach_distance_mm) - BALL_RADIUS
        limit = s.approach_limit
        if s.s_cmd >= limit:
            return self._enter(dc.replace(s, ending="no_contact"), "retract", t)
        slow, accel = 1e-3 * p.approach_speed_mm_s, 1e-3 * p.line_accel_mm_s2
        speed = slow
        if s.s_cmd < slow_from:
            reach_slow = math.sqrt(slow * slow + 2 * accel * (slow_from - s.s_cmd))
            speed = min(1e-3 * p.fast_speed_mm_s, reach_slow)
        s_cmd, v_cmd = line_step(s.s_cmd, s.v_cmd, limit, speed, accel, self._period)
        return self._move_to(s, s_cmd, v_cmd, u, t)

    def _settle(self, s: ControllerState, t, q_meas, force) -> ControllerState:
        p = self._protocol
        u = direction_vector(s.target.direction)
        if s.v_cmd != 0.0:
            s_cmd, v_cmd = brake(s.s_cmd, s.v_cmd, 1e-3 * p.stop_accel_mm_s2, self._period)
            s = self._move_to(s, s_cmd, v_cmd, u, t)
            if s.mode != "settle":
                return s
        buffer = (*s.buffer, force)
        s = dc.replace(s, buffer=buffer)
        n = p.settle_window
        held = t - s.t_mode
        if held < p.settle_min_s or len(buffer) < 2 * n:
            return s
        recent = float(np.mean(buffer[-n:]))
        previous = float(np.mean(buffer[-2 * n : -n]))
        settled = abs(recent - previous) < p.settle_tolerance_n + p.settle_relative * abs(recent)
        if not settled and held < p.settle_max_s:
            return s
        d_mm = 1e3 * float((self._ik_for(s.obstacle).ball_center(q_meas) - s.crossing) @ u)
        s = dc.replace(
            s,
            samples_d=(*s.samples_d, d_mm),
            samples_f=(*s.samples_f, recent),
            unsettled=s.unsettled + (0 if settled else 1),
        )
        if s.step >= p.n_steps:
            return self._enter(dc.replace(s, ending="ok"), "retract", t)
        return self._enter(dc.replace(s, step=s.step + 1), "press", t)

    def _press(self, s: ControllerState, t, _q_meas, _force) -> ControllerState:
        p = self._protocol
        u = direction_vector(s.target.direction)
        s_contact = float((s.crossing - s.p_WS0) @ u)
        goal = s_contact + 1e-3 * p.press_step_mm * s.step
        s_cmd, v_cmd = line_step(
            s.s_cmd,
            s.v_cmd,
            goal,
            1e-3 * p.press_speed_mm_s,
            1e-3 * p.line_accel_mm_s2,
            self._period,
        )
        s = self._move_to(s, s_cmd, v_cmd, u, t)
        if s.mode == "press" and s_cmd >= goal:
            return self._enter(s, "settle", t)
        return s

    def _retract(self, s: ControllerState, t, _q_meas, _force) -> ControllerState:
        p = self._protocol
        u = direction_vector(s.target.direction)
        s_cmd, v_cmd = line_step(
            s.s_cmd,
            s.v_cmd,
            0.0,
            1e-3 * p.retract_speed_mm_s,
            1e-3 * p.stop_accel_mm_s2,
            self._period,
        )
        s = self._move_to(s, s_cmd, v_cmd, u, t)
        if s.mode == "retract" and s_cmd <= 0.0:
            return self._finish(self._enter(s, "idle", t), t)
        return s

    def _move_to(self, s: ControllerState, s_cmd: float, v_cmd: float, u, t) -> ControllerState:
        """Commands the ball centre to s_cmd (m, moving at v_cmd m/s) along the line; if the
        differential IK fails, the probe ends ``fault:ik_lost`` (retracting first unless it is
        already retracting)."""
        q = self._ik_for(s.obstacle).track(s.q_cmd, s.p_WS0 + s_cmd * u, s.R_WB)
        if q is not None:
            return dc.replace(s, q_cmd=q, s_cmd=s_cmd, v_cmd=v_cmd)
        s = dc.replace(s, ending="fault:ik_lost", v_cmd=0.0)
        if s.mode == "retract":
            return self._finish(self._enter(s, "idle", t), t)
        return self._enter(s, "retract", t)

    # ----------------------------------------------------------------- results
    def _unreachable(self, s: ControllerState, t, reason: str) -> ControllerState:
        result = ProbeResult(
            target=s.target, status="unreachable", t_start=t, t_end=t, extra={"reason": reason}
        )
        return dc.replace(s, mode="idle", last_index=s.target.index, result=result)

    def _finish(self, s: ControllerState, t) -> ControllerState:
        p = self._protocol
        d = np.array(s.samples_d)
        f = np.array(s.samples_f)
        status = s.ending or "timeout"
        if status == "ok" and d.size != p.n_samples:
            status = "timeout"
        extra: dict = {
            "tare_n": s.tare,
            "force_max_n": s.force_max,
            "unsettled_samples": s.unsettled,
        }
        for mode, duration in s.phase_times:
            if mode != "idle":
                key = f"time_{_PHASE_OF_MODE.get(mode, mode)}_s"
                extra[key] = extra.get(key, 0.0) + duration
        hardness = r2 = math.nan
        if d.size >= p.min_fit_samples and np.ptp(d) > 0:
            fits = fit_curve(d, f)
            hardness, r2 = fits.linear.slope, fits.linear.r2
            extra.update(fits.as_dict())
            extra["penetration_mm"] = contact_penetration_mm(d, f, self._contact_exponent)
        result = ProbeResult(
            target=s.target,
            status=status,
            contact_point=s.contact,
            displacement_mm=d,
            force_n=f,
            hardness_n_per_mm=hardness,
            fit_r2=r2,
            t_start=s.t_start,
            t_end=t,
            extra=extra,
        )
        return dc.replace(s, mode="idle", last_index=s.target.index, result=result)
