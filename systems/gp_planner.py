"""The planner system: the raw cloud and each probe's result in, the next target out.

Inputs ``object_cloud`` (abstract: an (n, 3) array of p_W (m), or an object with
``.points`` and optionally ``.normals`` such as :class:`hardprobe.perception.ObjectCloud`;
None until the capture) and ``probe_result`` (abstract:
:class:`~hardprobe.probing.records.ProbeResult` or None). Outputs ``target`` (abstract:
:class:`~hardprobe.probing.records.ProbeTarget` or None), ``hardness_map`` (abstract:
:class:`~hardprobe.planning.HardnessMap`, or None before the cloud) and ``done`` (a
1-vector, 1.0 once the planner has no target left).

The Context holds everything that decides the plan (:class:`PlannerState`): the captured
cloud, the absorbed results and the pending target, whose ``index`` is the sequence number
a result must carry to be absorbed. A periodic unrestricted update takes the cloud once it
is available and publishes the first target, then absorbs each result that answers the
pending target and publishes the next one. The
:class:`~hardprobe.planning.TwoLayerGpPlanner` with its factorisations is a cache derived
from that state: advanced in place when the state extends the history it has seen, rebuilt
by replaying the state's results otherwise (e.g. after the Context was reset); a replayed
result whose logged target differs from the planner's choice for it gives a
:class:`ReplayWarning`.
"""

from __future__ import annotations

import hashlib
import warnings
from dataclasses import dataclass, replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, Context, LeafSystem, State

from hardprobe.planning import TwoLayerGpPlanner
from hardprobe.probing.records import ProbeResult, ProbeTarget


@dataclass(frozen=True)
class PlannerState:
    """The planner's abstract state.

    Attributes:
        cloud: the captured raw cloud T0, (n, 3) (m), or None before the capture.
        normals: its outward normals (n, 3), or None.
        results: the absorbed probe results, in order.
        target: the pending target, or None (before the capture, or when done).
    """

    cloud: np.ndarray | None = None
    normals: np.ndarray | None = None
    results: tuple[ProbeResult, ...] = ()
    target: ProbeTarget | None = None

    @property
    def done(self) -> bool:
        return self.cloud is not None and self.target is None

    def __deepcopy__(self, memo) -> PlannerState:
        """Shared, not copied: the planner replaces its state, never changes it (or its arrays)
        in place, so Drake's two clones per periodic update can be free (a deep copy of T0 and
        40 results took ~0.7 ms, x200 per robot second; issue 13)."""
        return self


def _result_key(result: ProbeResult) -> tuple:
    """What the planner learns from a result, comparable by value (NaN mapped to None)."""
    contact = None if result.contact_point is None else tuple(result.contact_point.tolist())
    k = float(result.hardness_n_per_mm)
    return (result.index, result.status, contact, k if np.isfinite(k) else None)


def _cloud_key(cloud: np.ndarray, normals: np.ndarray | None) -> str:
    digest = hashlib.sha1(np.ascontiguousarray(cloud).tobytes())
    if normals is not None:
        digest.update(np.ascontiguousarray(normals).tobytes())
    return digest.hexdigest()


class ReplayWarning(UserWarning):
    """A replayed result whose logged target is not the one the planner chose again."""


def _check_replayed(chosen: ProbeTarget | None, result: ProbeResult) -> None:
    """Warns (one line) when ``result``'s target differs from the planner's choice ``chosen``
    for it: a resumed session then does not reproduce an uninterrupted one."""
    logged = result.target
    if (
        chosen is not None
        and chosen.phase == logged.phase
        and chosen.direction == logged.direction
        and np.allclose(chosen.point, logged.point, rtol=0.0, atol=1e-9)
    ):
        return
    there = (
        "none (the planner is done)"
        if chosen is None
        else (f"{np.round(chosen.point, 4).tolist()} {chosen.direction} (phase {chosen.phase})")
    )
    warnings.warn(
        f"replay: probe {logged.index} was logged at {np.round(logged.point, 4).tolist()} "
        f"{logged.direction} (phase {logged.phase}) but the planner now chooses {there}: the "
        "camera cloud or the planner changed since the session started, so this session does "
        "not reproduce an uninterrupted one",
        ReplayWarning,
        stacklevel=2,
    )


class GpPlanner(LeafSystem):
    """Runs :class:`~hardprobe.planning.TwoLayerGpPlanner` between probes.

    Args:
        period: update period (s).
        **planner_options: keyword arguments of ``TwoLayerGpPlanner`` (``num1``, ``num2``,
            ``strategy``, ``seed``, ...).
    """

    def __init__(self, period: float = 0.01, **planner_options) -> None:
        super().__init__()
        if not period > 0.0:
            raise ValueError(f"period must be > 0 s, got {period}")
        if "cloud" in planner_options or "normals" in planner_options:
            raise ValueError("the cloud and its normals come from the object_cloud input port")
        self._options = dict(planner_options)
        self._cache: tuple[str, tuple, TwoLayerGpPlanner] | None = None
        self._cloud_in = self.DeclareAbstractInputPort("object_cloud", AbstractValue.Make(None))
        self._result_in = self.DeclareAbstractInputPort("probe_result", AbstractValue.Make(None))
        self._state = self.DeclareAbstractState(AbstractValue.Make(PlannerState()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._update)
        on_state = {self.abstract_state_ticket(self._state)}
        self.DeclareAbstractOutputPort(
            "target", lambda: AbstractValue.Make(None), self._calc_target, on_state
        )
        self.DeclareAbstractOutputPort(
            "hardness_map", lambda: AbstractValue.Make(None), self._calc_map, on_state
        )
        self.DeclareVectorOutputPort("done", 1, self._calc_done, on_state)

    def planner_state(self, context: Context) -> PlannerState:
        """The :class:`PlannerState` in ``context``."""
        return context.get_abstract_state(self._state).get_value()

    def set_results(self, context: Context, results) -> None:
        """Starts ``context`` from the probe results of a resumed session (in index order):
        they are replayed into the planner once the cloud arrives, not probed again."""
        results = tuple(sorted(results, key=lambda r: r.index))
        context.get_mutable_abstract_state(self._state).set_value(PlannerState(results=results))

    def _planner(self, state: PlannerState) -> TwoLayerGpPlanner:
        """The cached planner brought to ``state``'s history (advanced or replayed)."""
        key = _cloud_key(state.cloud, state.normals)
        history = tuple(_result_key(r) for r in state.results)
        if self._cache is not None:
            cached_key, cached_history, planner = self._cache
            if cached_key == key and history[: len(cached_history)] == cached_history:
                start = len(cached_history)
            else:
                planner = None
        else:
            planner = None
        if planner is None:
            planner = TwoLayerGpPlanner(state.cloud, normals=state.normals, **self._options)
            start = 0
        for result in state.results[start:]:
            _check_replayed(planner.next_target(), result)
            planner.add_measurement(result)
        self._cache = (key, history, planner)
        return planner

    def _read_cloud(self, context: Context) -> tuple[np.ndarray, np.ndarray | None] | None:
        if not self._cloud_in.HasValue(context):
            return None
        value = self._cloud_in.Eval(context)
        if value is None:
            return None
        points = np.array(getattr(value, "points", value), dtype=float)
        normals = getattr(value, "normals", None)
        return points, None if normals is None else np.array(normals, dtype=float)

    def _update(self, context: Context, state: State) -> None:
        current = self.planner_state(context)
        if current.cloud is None:
            cloud = self._read_cloud(context)
            if cloud is None:
                return
            # Results already in the state (a resumed session) are replayed, not re-probed.
            new = replace(current, cloud=cloud[0], normals=cloud[1])
            new = replace(new, target=self._planner(new).next_target())
        else:
            if current.target is None or not self._result_in.HasValue(context):
                return
            result = self._result_in.Eval(context)
            if not isinstance(result, ProbeResult) or result.index != current.target.index:
                return
            new = replace(current, results=current.results + (result,))
            new = replace(new, target=self._planner(new).next_target())
        state.get_mutable_abstract_state(self._state).set_value(new)

    def _calc_target(self, context: Context, output: AbstractValue) -> None:
        output.set_value(self.planner_state(context).target)

    def _calc_map(self, context: Context, output: AbstractValue) -> None:
        state = self.planner_state(context)
        output.set_value(None if state.cloud is None else self._planner(state).hardness_map())

    def _calc_done(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, 1.0 if self.planner_state(context).done else 0.0)
