"""Real-time pacing that never catches up, for the session Diagram on the real cell.

Drake's ``Simulator`` with a target real-time rate sleeps when the simulation is ahead of the
wall clock and runs as fast as it can when it is behind, until simulated time is back on
schedule (``Simulator::PauseIfTooFast``). On the real cell simulated time is the probe
controller's clock: after this process stalls for a second (the GIL held by planning, a busy
machine) the controller would run that second's trajectory in a burst, commanding the arm
faster than the protocol's speeds (the cell process caps servoJ targets only at the UR5e's
joint speed limit), and it would judge the probe (an approach's travel limit, a settle window)
on samples that did not advance with its clock: once a silent controller froze the samples
during such a burst, the approach ran to its travel limit and was logged ``no_contact`` before
the stale-data fault (docs/design.md §7). :class:`NoCatchUp` restarts Drake's real-time
baseline whenever the simulation has fallen more than ``max_lag`` behind, so after a stall the
controller goes on from where it was, at real time.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from pydrake.systems.framework import EventStatus

#: Default lag (s) past which the baseline restarts: about one period of the real cell's
#: controller (``hardware.control_period``, 8 ms).
MAX_LAG_S = 0.01


class NoCatchUp:
    """A simulator monitor (``simulator.set_monitor(NoCatchUp(simulator))``), or a part of one:
    call it with the root context after every step.

    Args:
        simulator: the ``Simulator`` whose real-time rate is set (> 0).
        max_lag: how far (s of wall time) the simulation may fall behind before its real-time
            baseline restarts (``Simulator.ResetStatistics``) at the current time.
        clock: the wall clock (s); Drake's is steady_clock, i.e. ``time.monotonic``.
    """

    def __init__(
        self,
        simulator,
        max_lag: float = MAX_LAG_S,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        rate = simulator.get_target_realtime_rate()
        if not rate > 0.0:
            raise ValueError(f"NoCatchUp needs a target real-time rate > 0, got {rate}")
        if not max_lag > 0.0:
            raise ValueError(f"max_lag must be > 0 (s), got {max_lag}")
        self._simulator, self._rate, self._max_lag, self._clock = simulator, rate, max_lag, clock
        self._baseline: tuple[float, float] | None = None

    def __call__(self, root_context) -> EventStatus:
        t, now = root_context.get_time(), self._clock()
        if self._baseline is not None:
            t0, wall0 = self._baseline
            if (now - wall0) - (t - t0) / self._rate <= self._max_lag:
                return EventStatus.DidNothing()
        self._simulator.ResetStatistics()
        self._baseline = (t, now)
        return EventStatus.DidNothing()
