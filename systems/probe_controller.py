"""The probe controller: travel -> tare -> approach -> press -> retract, as one LeafSystem.

Inputs ``ur5e.position_measured`` (6, rad), ``stylus.force`` (1, N, compressive along the
stylus axis) and ``target`` (abstract ``ProbeTarget | None``); outputs ``ur5e.position`` (6,
rad, the command), ``probe_result`` (abstract ``ProbeResult | None``: the last finished probe,
held until the next ends) and ``status`` (abstract :class:`ControllerStatus`). It uses no
sim-only port, so it runs unchanged against the hardware station (docs/design.md §3).
It takes a small :class:`ProbeControllerConfig` (the cell's layout, the start joints, the
command period, the contact law), not a scenario.

The IK keeps the arm's links clear of the table and of the object's bounding box (W, m; see
:mod:`hardprobe.systems.probe_ik`). The box comes from the optional abstract input
``object_cloud`` (anything with ``.points``, e.g. the camera system's T0), read when a probe
starts and kept in the state for that probe; without it, the constructor's ``obstacle_aabb``.

Protocol (docs/design.md §4, :class:`hardprobe.probing.protocol.ProbeProtocol`): a new
target (an ``index`` different from the last handled one) is planned by
:func:`hardprobe.systems.probe_planning.plan_probe` (standoff IK, probe line, travel); an
unreachable one ends ``unreachable`` at once, without moving. Otherwise: travel in joint space
(:class:`hardprobe.probing.motion.TravelPlan`) until the arm is still at the standoff; tare the
force there; approach along the line (fast, then ``approach_speed_mm_s`` over the slow zone,
:func:`hardprobe.probing.approach.slow_zone_mm` of the target's ``surface_std``) until the
tared force exceeds the threshold on ``debounce_samples`` consecutive readings; record the
contact point p_WC = ball centre + R u at the first of those readings; a contact crossed
faster than the approach speed (a surface nearer than expected) backs off 2 mm and approaches
again slowly (``backoff``); hold, take the contact sample, then press ``n_steps`` steps of
``press_step_mm`` relative to the contact, each held until the force settles; retract to
the standoff and publish the result. Every line motion commands the joints of the plan's
joint-space spline at the ball's distance along the line
(:class:`hardprobe.systems.probe_planning.ProbeLine`: no IK while moving). Displacements are
the ball centre's travel along u since the contact, from the *measured* joint positions by
forward kinematics (mm). Limits end a probe ``overload`` (retract at once), ``no_contact`` or
``timeout``.

Details: the debounce and the tare count controller periods (one force reading each); line
motions ramp at ``line_accel_mm_s2`` so the stylus's inertia does not read as force (the press
steps, in contact, at ``press_accel_mm_s2``); the travel path is checked for collisions at
samples before moving (else ``unreachable``). The
controller runs at the station's command period (``Scenario.command_period``: the sim's
command interpolator differentiates at it, the real cell sends at it): 2 ms commands into a
1 ms interpolator made a 500 Hz ripple that read as a -0.02 N offset while moving and raised
the hardness 6-7 % (measured).

All state lives in one abstract state value (:class:`ControllerState`: the probe in hand, the
line motion, the mode's clock and a :class:`PressRecord` of what was measured), replaced in a
periodic unrestricted update; every commanded joint step is clipped to the UR5e's velocity limit
(pi rad/s) times the period.

The module is ~500 lines because it is the one mode machine (a handler per mode and the
result); the motion profiles (:mod:`hardprobe.probing.motion`), the probe planning
(:mod:`hardprobe.systems.probe_planning`), the IK and the curve fit live in their own modules.
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from hardprobe.frames import BALL_RADIUS, direction_vector
from hardprobe.models.cell import CellLayout
from hardprobe.probing.approach import slow_zone_mm
from hardprobe.probing.faults import fault_status
from hardprobe.probing.hardness import CONTACT_LAW_EXPONENT, curve_hardness
from hardprobe.probing.motion import brake, line_step
from hardprobe.probing.protocol import ProbeProtocol
from hardprobe.probing.records import ProbeResult, ProbeTarget
from hardprobe.systems.probe_ik import START_Q, ProbeIk
from hardprobe.systems.probe_planning import ProbePlan, plan_probe

#: Modes of the state machine, in probe order.
MODES: tuple[str, ...] = (
    "idle",
    "travel",
    "tare",
    "approach",
    "backoff",
    "settle",
    "press",
    "retract",
)

#: Travel ends when, after the planned time, every joint is within _ARRIVED_RAD (rad) of its
#: goal and moves slower than _SETTLED_RAD_S (rad/s, from consecutive measured positions) on
#: _SETTLED_PERIODS consecutive periods, or _ARRIVAL_GRACE_S (s) later at the latest.
_ARRIVED_RAD = 2e-3
_SETTLED_RAD_S = 0.01
_SETTLED_PERIODS = 5
_ARRIVAL_GRACE_S = 1.0
#: A contact crossed at a commanded speed above _FAST_FACTOR times the approach speed (a
#: surface nearer than the slow zone) backs off to _BACKOFF_M (m) before the crossing and
#: approaches again at the slow speed: the crossing read at 50 mm/s is late (0.24 mm,
#: measured) and its curve's slope 4 % high.
_FAST_FACTOR = 1.05
_BACKOFF_M = 2e-3
#: Phase names of the result's times (``extra["time_<phase>_s"]``): holding for a sample
#: counts as pressing.
_PHASE_OF_MODE = {"settle": "press", "backoff": "approach"}


@dc.dataclass(frozen=True)
class ProbeControllerConfig:
    """What the controller needs of its cell: the layout (for its IK plant), the start
    joints (rad, replaced by the measured ones at initialization), the period (s) of the
    station's ``ur5e.position`` commands, and the exponent of the contact law used for the
    penetration estimate (:data:`CONTACT_LAW_EXPONENT`: 2 in the sim, 1.5 on the real cell)."""

    cell: CellLayout = CellLayout()
    q_start: tuple[float, ...] = START_Q
    period: float = 0.002
    contact_law_exponent: float = CONTACT_LAW_EXPONENT["sim"]


@dc.dataclass(frozen=True)
class ControllerStatus:
    """What the controller is doing: its mode (one of MODES) and the current target's index."""

    mode: str
    target_index: int | None

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"unknown controller mode {self.mode!r}; expected one of {MODES}")


@dc.dataclass(frozen=True)
class PressRecord:
    """What a probe measured so far: the tare (N), the debounce count, the ball centre at
    its first reading (``crossing``, W, m) and the commanded speed then (``crossing_speed``,
    m/s), the contact point p_WC, the press step, the
    (displacement mm, force N) samples, how many of them did not settle, the largest tared
    force (N)."""

    tare: float = 0.0
    above: int = 0
    crossing: np.ndarray | None = None
    crossing_speed: float = 0.0
    contact: np.ndarray | None = None
    step: int = 0
    samples_d: tuple[float, ...] = ()
    samples_f: tuple[float, ...] = ()
    unsettled: int = 0
    force_max: float = 0.0


@dc.dataclass(frozen=True)
class ControllerState:
    """Everything the controller remembers (the abstract state).

    The probe in hand: ``target``, the ``obstacle`` box its IK avoids, its ``plan`` and
    ``t_start``; the motion: ``q_cmd`` (rad) and the ball centre's distance ``s_cmd`` (m) from
    p_WS0 along u with its speed ``v_cmd`` (m/s); the approach's slow zone ``slow_mm`` (mm),
    the distance ``s_slow`` (m) from which it is slow and how often it backed off a contact
    met at speed (``backoffs``); the travel's arrival check (the last measured joints
    ``q_meas_prev``, how many periods in a row the arm has been ``settled``); the mode's clock:
    ``mode``, ``t_mode``, ``phase_times`` and the force ``buffer`` of the mode; the measurement
    (``record``); how it ends (``ending``) and the last finished probe (``last_index``,
    ``result``).
    """

    mode: str = "idle"
    q_cmd: np.ndarray = dc.field(default_factory=lambda: np.zeros(6))
    last_index: int | None = None
    target: ProbeTarget | None = None
    obstacle: tuple | None = None
    plan: ProbePlan | None = None
    t_start: float = 0.0
    t_mode: float = 0.0
    phase_times: tuple[tuple[str, float], ...] = ()
    s_cmd: float = 0.0
    v_cmd: float = 0.0
    slow_mm: float = 0.0
    s_slow: float = 0.0
    backoffs: int = 0
    q_meas_prev: np.ndarray | None = None
    settled: int = 0
    buffer: tuple[float, ...] = ()
    record: PressRecord = PressRecord()
    ending: str = ""
    result: ProbeResult | None = None

    def __deepcopy__(self, memo) -> ControllerState:
        """Shared, not copied: the controller never changes a state (or its arrays) in place,
        it replaces it, so Drake's per-update clone of the abstract state can be free (a real
        deep copy cost ~20 % of the simulation's wall time)."""
        return self

    def replace(self, **changes) -> ControllerState:
        """This state with ``changes`` (fields by name), by :func:`_replaced`."""
        return _replaced(self, changes)

    def recorded(self, **changes) -> ControllerState:
        """This state with ``changes`` to its :class:`PressRecord`."""
        return _replaced(self, {"record": _replaced(self.record, changes)})


def _replaced(value, changes: dict):
    """The frozen dataclass ``value`` with ``changes`` (fields by name): ``dataclasses.replace``
    without its ``__init__`` call over every field, which at several calls per 2 ms update cost
    ~5 % of a session's CPU (issue 13). Neither state class derives or checks a field, so
    nothing is skipped."""
    unknown = changes.keys() - value.__dict__.keys()
    if unknown:
        raise TypeError(f"{type(value).__name__} has no field {sorted(unknown)}")
    new = object.__new__(type(value))
    new.__dict__.update(value.__dict__)
    new.__dict__.update(changes)
    return new


def _aabb_key(aabb) -> tuple | None:
    """A bounding box (min, max) as a hashable key, rounded to 0.1 mm."""
    if aabb is None:
        return None
    lo, hi = (np.round(np.asarray(v, dtype=float).reshape(3), 4) for v in aabb)
    return (tuple(lo.tolist()), tuple(hi.tolist()))


class ProbeController(LeafSystem):
    """Approach-press-retract probe controller (see the module docstring).

    Args:
        config: the cell's layout, start joints, command period and contact law.
        protocol: the probe protocol's numbers.
        obstacle_aabb: (min, max) of the object's cloud bounding box in W (m), or None.
    """

    def __init__(
        self,
        config: ProbeControllerConfig | None = None,
        protocol: ProbeProtocol | None = None,
        obstacle_aabb=None,
    ) -> None:
        super().__init__()
        config = config if config is not None else ProbeControllerConfig()
        period = config.period
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"period must be a positive number of seconds, got {period}")
        self._protocol = protocol if protocol is not None else ProbeProtocol()
        self._config = config
        self._iks: dict[tuple | None, ProbeIk] = {}
        self._default_obstacle = _aabb_key(obstacle_aabb)
        self._ik = self._ik_for(self._default_obstacle)
        self._period = float(period)
        self._max_step = self._ik.v_max * self._period
        q0 = np.asarray(config.q_start, dtype=float)
        self._q_in = self.DeclareVectorInputPort("ur5e.position_measured", 6)
        self._force_in = self.DeclareVectorInputPort("stylus.force", 1)
        self._target_in = self.DeclareAbstractInputPort("target", AbstractValue.Make(None))
        self._cloud_in = self.DeclareAbstractInputPort("object_cloud", AbstractValue.Make(None))
        self._state = self.DeclareAbstractState(AbstractValue.Make(ControllerState(q_cmd=q0)))
        # The command again as a discrete state, so that Drake computes the ``ur5e.position``
        # output (read every period) without calling Python.
        self._q_cmd = self.DeclareDiscreteState(q0)
        # Outputs read only the state: no direct feedthrough, so a station whose outputs
        # conservatively depend on ``ur5e.position`` (the hardware one) closes no algebraic loop.
        on_state = {self.abstract_state_ticket(self._state)}
        self.DeclareStateOutputPort("ur5e.position", self._q_cmd)
        self.DeclareAbstractOutputPort(
            "probe_result", lambda: AbstractValue.Make(None), self._output_result, on_state
        )
        self.DeclareAbstractOutputPort(
            "status",
            lambda: AbstractValue.Make(ControllerStatus("idle", None)),
            self._output_status,
            on_state,
        )
        self._neg_max_step = -self._max_step
        self._handlers = {
            "travel": self._travel,
            "tare": self._tare,
            "approach": self._approach,
            "backoff": self._backoff,
            "settle": self._settle,
            "press": self._press,
            "retract": self._retract,
        }
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialize)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._period, 0.0, self._update)

    @property
    def protocol(self) -> ProbeProtocol:
        return self._protocol

    @property
    def period(self) -> float:
        """The update (command) period (s)."""
        return self._period

    @property
    def ik(self) -> ProbeIk:
        """The controller's IK for the constructor's obstacle box (its own plant: table, arm,
        stylus, obstacle box)."""
        return self._ik

    def last_result(self, context) -> ProbeResult | None:
        """The last finished probe in ``context`` (the ``probe_result`` output's value, read
        from the state without evaluating the port)."""
        return self._read(context).result

    def interrupted_result(
        self, context, status: str, extra: dict | None = None
    ) -> ProbeResult | None:
        """The probe in progress in ``context`` ended now with ``status`` (e.g. a fault), with
        the curve recorded so far and ``extra`` plus its ``mode``; None while idle."""
        state = self._read(context)
        if state.mode == "idle" or state.target is None:
            return None
        return ProbeResult(
            target=state.target,
            status=status,
            contact_point=state.record.contact,
            displacement_mm=np.array(state.record.samples_d),
            force_n=np.array(state.record.samples_f),
            t_start=state.t_start,
            t_end=context.get_time(),
            extra={**(extra or {}), "mode": state.mode},
        )

    def _ik_for(self, obstacle: tuple | None) -> ProbeIk:
        """The IK with ``obstacle`` as its box: a cache keyed by the box (pure in the box)."""
        if obstacle not in self._iks:
            self._iks[obstacle] = ProbeIk(self._config.cell, obstacle)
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

    def _output_result(self, context, output) -> None:
        output.set_value(self._read(context).result)

    def _output_status(self, context, output) -> None:
        state = self._read(context)
        index = state.target.index if state.target is not None else None
        output.set_value(ControllerStatus(state.mode, index))

    # ----------------------------------------------------------------- updates
    def _initialize(self, context, state) -> None:
        q = np.asarray(self._q_in.Eval(context), dtype=float).copy()
        new = self._read(context).replace(q_cmd=q)
        state.get_mutable_abstract_state(self._state).set_value(new)
        state.get_mutable_discrete_state(self._q_cmd).SetFromVector(q)

    def _update(self, context, state) -> None:
        old = self._read(context)
        t = context.get_time()
        q_meas = np.asarray(self._q_in.Eval(context), dtype=float)
        force = float(self._force_in.Eval(context)[0])
        target = self._target_in.Eval(context)
        new = self._step(old, t, q_meas, force, target, context)
        if new is old:
            return
        step = np.minimum(np.maximum(new.q_cmd - old.q_cmd, self._neg_max_step), self._max_step)
        q_cmd = old.q_cmd + step
        state.get_mutable_abstract_state(self._state).set_value(new.replace(q_cmd=q_cmd))
        state.get_mutable_discrete_state(self._q_cmd).SetFromVector(q_cmd)

    def _step(self, s: ControllerState, t, q_meas, force, target, context) -> ControllerState:
        p = self._protocol
        if s.mode == "idle":
            if target is not None and target.index != s.last_index:
                return self._start(s, t, q_meas, target, self._obstacle(context))
            return s
        if t - s.t_start > p.timeout_s and not s.ending:
            if s.mode in ("travel", "tare"):
                return self._finish(s.replace(ending="timeout", q_cmd=q_meas.copy()), t)
            s = self._enter(s.replace(ending="timeout"), "retract", t)
        tared = force - s.record.tare
        if s.mode in ("approach", "settle", "press"):
            if tared > s.record.force_max:
                s = s.recorded(force_max=tared)
            if tared > p.force_limit_n:
                return self._enter(s.replace(ending="overload"), "retract", t)
        return self._handlers[s.mode](s, t, q_meas, tared if s.mode != "tare" else force)

    def _enter(self, s: ControllerState, mode: str, t: float) -> ControllerState:
        """Switches mode, booking the time spent in the previous one."""
        times = (*s.phase_times, (s.mode, t - s.t_mode))
        return s.replace(mode=mode, t_mode=t, phase_times=times, buffer=())

    def _start(
        self, s: ControllerState, t, q_meas, target: ProbeTarget, obstacle: tuple | None
    ) -> ControllerState:
        slow_mm = slow_zone_mm(self._protocol, target.surface_std)
        fresh = ControllerState(
            mode="idle",
            q_cmd=s.q_cmd,
            last_index=s.last_index,
            target=target,
            obstacle=obstacle,
            t_start=t,
            t_mode=t,
            slow_mm=slow_mm,
            s_slow=1e-3 * (self._protocol.standoff_mm - slow_mm) - BALL_RADIUS,
            result=s.result,
        )
        plan = plan_probe(self._ik_for(obstacle), self._protocol, q_meas, target)
        if isinstance(plan, str):
            return self._unreachable(fresh, t, plan)
        return fresh.replace(mode="travel", plan=plan)

    # ----------------------------------------------------------------- modes
    def _travel(self, s: ControllerState, t, q_meas, _force) -> ControllerState:
        travel = s.plan.travel
        elapsed = t - s.t_mode
        q_cmd = travel.position(elapsed)
        settled = 0
        if elapsed >= travel.duration and s.q_meas_prev is not None:
            still = np.max(np.abs(q_meas - s.q_meas_prev)) < _SETTLED_RAD_S * self._period
            if still and np.max(np.abs(q_meas - travel.waypoints[-1])) < _ARRIVED_RAD:
                settled = s.settled + 1
        if settled >= _SETTLED_PERIODS or elapsed >= travel.duration + _ARRIVAL_GRACE_S:
            s = s.replace(q_cmd=q_cmd, s_cmd=0.0, v_cmd=0.0, q_meas_prev=None, settled=0)
            return self._enter(s, "tare", t)
        return s.replace(q_cmd=q_cmd, q_meas_prev=q_meas.copy(), settled=settled)

    def _tare(self, s: ControllerState, t, _q_meas, raw_force) -> ControllerState:
        p = self._protocol
        if t - s.t_mode < p.tare_settle_s:
            return s
        buffer = (*s.buffer, raw_force)
        if len(buffer) < p.tare_samples:
            return s.replace(buffer=buffer)
        return self._enter(s.recorded(tare=float(np.mean(buffer))), "approach", t)

    def _approach(self, s: ControllerState, t, q_meas, force) -> ControllerState:
        p = self._protocol
        r = s.record
        u = direction_vector(s.target.direction)
        if force > p.contact_threshold_n:
            if r.above == 0:
                crossing = self._ik_for(s.obstacle).ball_center(q_meas)
                s = s.recorded(crossing=crossing, crossing_speed=s.v_cmd)
            s = s.recorded(above=r.above + 1)
            if s.record.above >= p.debounce_samples:
                contact = s.record.crossing + BALL_RADIUS * u
                return self._enter(s.recorded(step=0, contact=contact), "settle", t)
        elif r.above or r.crossing is not None:
            s = s.recorded(above=0, crossing=None)
        slow_from = s.s_slow
        limit = s.plan.approach_limit
        if s.s_cmd >= limit:
            return self._enter(s.replace(ending="no_contact"), "retract", t)
        slow, accel = 1e-3 * p.approach_speed_mm_s, 1e-3 * p.line_accel_mm_s2
        speed = slow
        if s.s_cmd < slow_from:
            reach_slow = math.sqrt(slow * slow + 2 * accel * (slow_from - s.s_cmd))
            speed = min(1e-3 * p.fast_speed_mm_s, reach_slow)
        s_cmd, v_cmd = line_step(s.s_cmd, s.v_cmd, limit, speed, accel, self._period)
        return self._move_to(s, s_cmd, v_cmd, t)

    def _settle(self, s: ControllerState, t, q_meas, force) -> ControllerState:
        p = self._protocol
        u = direction_vector(s.target.direction)
        if s.v_cmd != 0.0:
            s_cmd, v_cmd = brake(s.s_cmd, s.v_cmd, 1e-3 * p.stop_accel_mm_s2, self._period)
            s = self._move_to(s, s_cmd, v_cmd, t)
            if s.mode != "settle":
                return s
        r = s.record
        fast = r.crossing_speed > _FAST_FACTOR * 1e-3 * p.approach_speed_mm_s
        if r.step == 0 and s.v_cmd == 0.0 and fast:
            s_crossing = float((r.crossing - s.plan.p_WS0) @ u)
            s = s.replace(s_slow=max(0.0, s_crossing - _BACKOFF_M), backoffs=s.backoffs + 1)
            s = s.recorded(above=0, crossing=None, crossing_speed=0.0, contact=None)
            return self._enter(s, "backoff", t)
        buffer = (*s.buffer, force)
        s = s.replace(buffer=buffer)
        n = p.settle_window
        held = t - s.t_mode
        if held < p.settle_min_s or len(buffer) < 2 * n:
            return s
        recent = float(np.mean(buffer[-n:]))
        previous = float(np.mean(buffer[-2 * n : -n]))
        settled = abs(recent - previous) < p.settle_tolerance_n + p.settle_relative * abs(recent)
        if not settled and held < p.settle_max_s:
            return s
        d_mm = 1e3 * float((self._ik_for(s.obstacle).ball_center(q_meas) - r.crossing) @ u)
        s = s.recorded(
            samples_d=(*r.samples_d, d_mm),
            samples_f=(*r.samples_f, recent),
            unsettled=r.unsettled + (0 if settled else 1),
        )
        if r.step >= p.n_steps:
            return self._enter(s.replace(ending="ok"), "retract", t)
        return self._enter(s.recorded(step=r.step + 1), "press", t)

    def _press(self, s: ControllerState, t, _q_meas, _force) -> ControllerState:
        p = self._protocol
        u = direction_vector(s.target.direction)
        s_contact = float((s.record.crossing - s.plan.p_WS0) @ u)
        goal = s_contact + 1e-3 * p.press_step_mm * s.record.step
        s_cmd, v_cmd = line_step(
            s.s_cmd,
            s.v_cmd,
            goal,
            1e-3 * p.press_speed_mm_s,
            1e-3 * p.press_accel_mm_s2,
            self._period,
        )
        s = self._move_to(s, s_cmd, v_cmd, t)
        if s.mode == "press" and s_cmd >= goal:
            return self._enter(s, "settle", t)
        return s

    def _backoff(self, s: ControllerState, t, _q_meas, _force) -> ControllerState:
        """Back along the line to ``s_slow`` (after a contact met at speed), then approach."""
        p = self._protocol
        s_cmd, v_cmd = line_step(
            s.s_cmd,
            s.v_cmd,
            s.s_slow,
            1e-3 * p.retract_speed_mm_s,
            1e-3 * p.stop_accel_mm_s2,
            self._period,
        )
        s = self._move_to(s, s_cmd, v_cmd, t)
        if s.mode == "backoff" and s_cmd == s.s_slow and v_cmd == 0.0:
            return self._enter(s, "approach", t)
        return s

    def _retract(self, s: ControllerState, t, _q_meas, _force) -> ControllerState:
        p = self._protocol
        s_cmd, v_cmd = line_step(
            s.s_cmd,
            s.v_cmd,
            0.0,
            1e-3 * p.retract_speed_mm_s,
            1e-3 * p.stop_accel_mm_s2,
            self._period,
        )
        s = self._move_to(s, s_cmd, v_cmd, t)
        if s.mode == "retract" and s_cmd <= 0.0:
            return self._finish(self._enter(s, "idle", t), t)
        return s

    def _move_to(self, s: ControllerState, s_cmd: float, v_cmd: float, t) -> ControllerState:
        """Commands the ball centre to s_cmd (m, moving at v_cmd m/s) along the line (the plan's
        joint-space spline); past the line's end the probe ends ``fault:ik_lost`` (retracting
        first unless it is already retracting)."""
        q = s.plan.line.q(s_cmd)
        if q is not None:
            return s.replace(q_cmd=q, s_cmd=s_cmd, v_cmd=v_cmd)
        s = s.replace(ending=fault_status("ik_lost"), v_cmd=0.0)
        if s.mode == "retract":
            return self._finish(self._enter(s, "idle", t), t)
        return self._enter(s, "retract", t)

    # ----------------------------------------------------------------- results
    def _unreachable(self, s: ControllerState, t, reason: str) -> ControllerState:
        result = ProbeResult(
            target=s.target, status="unreachable", t_start=t, t_end=t, extra={"reason": reason}
        )
        return s.replace(mode="idle", last_index=s.target.index, result=result)

    def _finish(self, s: ControllerState, t) -> ControllerState:
        p = self._protocol
        r = s.record
        d = np.array(r.samples_d)
        f = np.array(r.samples_f)
        status = s.ending or "timeout"
        if status == "ok" and d.size != p.n_samples:
            status = "timeout"
        extra: dict = {
            "approach_slow_mm": s.slow_mm,
            "approach_backoffs": s.backoffs,
            "line_error_um": 1e6 * s.plan.line.error if s.plan is not None else None,
            "tare_n": r.tare,
            "force_max_n": r.force_max,
            "unsettled_samples": r.unsettled,
        }
        for mode, duration in s.phase_times:
            if mode != "idle":
                key = f"time_{_PHASE_OF_MODE.get(mode, mode)}_s"
                extra[key] = extra.get(key, 0.0) + duration
        hardness, r2, fits = curve_hardness(
            d, f, p.min_fit_samples, self._config.contact_law_exponent
        )
        extra.update(fits)
        result = ProbeResult(
            target=s.target,
            status=status,
            contact_point=r.contact,
            displacement_mm=d,
            force_n=f,
            hardness_n_per_mm=hardness,
            fit_r2=r2,
            t_start=s.t_start,
            t_end=t,
            extra=extra,
        )
        return s.replace(mode="idle", last_index=s.target.index, result=result)
