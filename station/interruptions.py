"""How a session ends early: a hardware fault, or Ctrl-C.

On the real cell the station has a ``hardware.fault`` output (empty while healthy, else
``fault:<kind>: <message>``, :mod:`hardprobe.probing.faults`). When it turns non-empty the
probe in progress is logged as failed with status ``fault:<kind>`` and its partial curve; the
driver has already halted the arm, and nothing here moves it again or unlocks a protective
stop.

Ctrl-C during a run (:func:`deferred_interrupt`) only sets a flag, which the runner checks
between ``AdvanceTo`` calls: a KeyboardInterrupt raised inside ``AdvanceTo`` (from a Python
callback mid-step) leaves the simulator unable to advance again. The probe in progress then
finishes and retracts (:func:`finish_current_probe`) and no new one starts. A second Ctrl-C
raises KeyboardInterrupt at once; on the real cell the runner then halts the arm
(``HardwareStation.halt``) before it writes the outputs. A second Ctrl-C that arrives once the
probing is over, while the outputs are written, lets them be written, then halts and says
"stopped" as well.
"""

from __future__ import annotations

import contextlib
import dataclasses as dc
import signal
import threading
from collections.abc import Callable, Iterator

from pydrake.systems.analysis import Simulator

from hardprobe.probing.faults import fault_kind, fault_status
from hardprobe.probing.records import ProbeResult
from hardprobe.station.session import Session

#: The hardware station's fault output (not part of the station contract: sim has none).
FAULT_PORT = "hardware.fault"


def fault_result(session: Session, context, fault: str) -> ProbeResult | None:
    """The probe ``fault`` interrupted, as a ``fault:<kind>`` result: the controller's probe
    while it is not idle (with its partial curve), else the planner's pending target (issued,
    not yet started); None when the fault hit between the two."""
    status = fault_status(fault_kind(fault))
    controller = session.controller
    result = controller.interrupted_result(
        controller.GetMyContextFromRoot(context), status, {"reason": fault}
    )
    if result is not None:
        return result
    planner = session.planner
    target = planner.GetOutputPort("target").Eval(planner.GetMyContextFromRoot(context))
    if target is None:
        return None
    t = context.get_time()
    return ProbeResult(
        target=target,
        status=status,
        t_start=t,
        t_end=t,
        extra={"reason": fault, "mode": "idle"},
    )


@dc.dataclass
class Interrupt:
    """Ctrl-C during a run: ``requested`` by the first; once the runner is ``writing`` the
    outputs, a second one only sets ``stopped_while_writing`` (the probing is over, and raising
    there would lose the summary and the map; seen when a faster simulation finished the probe
    before the second Ctrl-C of a test arrived)."""

    requested: bool = False
    writing: bool = False
    stopped_while_writing: bool = False


@contextlib.contextmanager
def deferred_interrupt(interrupt: Interrupt) -> Iterator[None]:
    """While open, a first SIGINT sets ``interrupt.requested`` and a second raises
    KeyboardInterrupt (or, while ``interrupt.writing``, sets ``interrupt.stopped_while_writing``);
    the previous handler is restored on exit. Outside the main thread
    (where Python cannot set a handler) SIGINT keeps its handler."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def on_sigint(signum, frame) -> None:
        if not interrupt.requested:
            interrupt.requested = True
        elif interrupt.writing:
            interrupt.stopped_while_writing = True
        else:
            raise KeyboardInterrupt

    previous = signal.signal(signal.SIGINT, on_sigint)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def finish_current_probe(
    simulator: Simulator,
    probes_logged: Callable[[], int],
    probing: Callable[[], bool],
    timeout_s: float,
) -> None:
    """After Ctrl-C: lets the probe in progress (``probing()``) end and be logged
    (``probes_logged()`` grows), for at most ``timeout_s`` of robot time; returns at once
    between probes. A second Ctrl-C raises KeyboardInterrupt out of here. (The runner's
    monitor ends each ``AdvanceTo`` on the step the probe ends, so no new one starts.)"""
    print(
        "\ninterrupted: finishing the current probe and retracting (Ctrl-C again to stop now)",
        flush=True,
    )
    context = simulator.get_context()
    count, deadline = probes_logged(), context.get_time() + timeout_s
    while probing() and probes_logged() == count and context.get_time() < deadline:
        simulator.AdvanceTo(context.get_time() + 0.05)
