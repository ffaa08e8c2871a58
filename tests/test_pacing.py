"""Real-time pacing without catch-up (station/pacing.py): after a stall inside a step, Drake's
simulator runs ahead of the wall clock to get back on schedule; with ``NoCatchUp`` as its
monitor it goes on at real time from where it was.

A tiny Diagram (one LeafSystem with a 2 ms publish that sleeps ``STALL`` s once, at 0.1 s of
simulated time, as a GIL held by planning would stall the session) runs at real-time rate 1.
The bounds are one-sided: a busy machine only makes the wall clock run longer.
"""

from __future__ import annotations

import time

import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus, LeafSystem

from hardprobe.station.pacing import MAX_LAG_S, NoCatchUp

STALL = 0.5  # s of wall time, at 0.1 s of simulated time
END = 0.8  # s of simulated time


class _StallOnce(LeafSystem):
    def __init__(self) -> None:
        super().__init__()
        self.stalled_at: float | None = None  # wall time (time.monotonic) the stall ended
        self.DeclarePeriodicPublishEvent(0.002, 0.0, self._tick)

    def _tick(self, context) -> None:
        if self.stalled_at is None and context.get_time() >= 0.1:
            time.sleep(STALL)
            self.stalled_at = time.monotonic()


def _run(pacing: bool) -> tuple[float, list[tuple[float, float]]]:
    """Simulated and wall time (s) after every step from the end of the stall on, relative to
    it; and the wall time the run took after the stall."""
    builder = DiagramBuilder()
    stall = builder.AddSystem(_StallOnce())
    simulator = Simulator(builder.Build())
    simulator.set_target_realtime_rate(1.0)
    pace = NoCatchUp(simulator) if pacing else None
    samples: list[tuple[float, float]] = []

    def monitor(root_context):
        if pace is not None:
            pace(root_context)
        samples.append((root_context.get_time(), time.monotonic()))
        return EventStatus.Succeeded()

    simulator.set_monitor(monitor)
    simulator.Initialize()
    simulator.AdvanceTo(END)
    after = [(t, wall) for t, wall in samples if wall >= stall.stalled_at]
    t_s, wall_s = after[0]
    return [(t - t_s, wall - wall_s) for t, wall in after]


def test_drake_catches_up_after_a_stall():
    """The hazard: the simulation gets back on schedule, the stall's 0.5 s of simulated time in
    a burst (a 2 ms step here takes microseconds, so far under the 0.25 s allowed)."""
    ahead = max(t - wall for t, wall in _run(pacing=False))
    assert ahead > 0.25, f"simulated time ran at most {ahead:.3f} s ahead of the wall clock"


def test_no_catch_up_goes_on_at_real_time_after_a_stall():
    after = _run(pacing=True)
    ahead = max(t - wall for t, wall in after)
    assert ahead <= MAX_LAG_S + 0.005, f"simulated time ran {ahead:.3f} s ahead after the stall"
    assert after[-1][0] == pytest.approx(END - 0.1, abs=0.01)  # and it ran to the end


def test_no_catch_up_needs_a_real_time_rate():
    with pytest.raises(ValueError, match="real-time rate > 0"):
        NoCatchUp(Simulator(_StallOnce()))  # the rate is 0 (as fast as possible) by default
