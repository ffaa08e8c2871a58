"""Running a session: the simulator (in real time on hardware, never catching up after a stall:
:mod:`hardprobe.station.pacing`) until the planner reports done.

A monitor appends every finished probe to ``probes.jsonl`` before the next one starts, draws
it in Meshcat and advances the progress bar; at the end :mod:`hardprobe.station.outputs`
writes the other session files. ``resume`` continues a session folder
(:mod:`hardprobe.station.resume`). A hardware fault ends the run on the step it appears and
the outcome carries it (:mod:`hardprobe.station.interruptions`); it is not raised.
"""

from __future__ import annotations

import dataclasses as dc
import functools
import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, EventStatus
from threadpoolctl import threadpool_limits

from hardprobe.probing.records import ProbeResult, usable
from hardprobe.session_files import T0_NAME, ProbeLog, write_t0
from hardprobe.station.interruptions import (
    FAULT_PORT,
    Interrupt,
    deferred_interrupt,
    fault_result,
    finish_current_probe,
)
from hardprobe.station.outputs import write_outputs
from hardprobe.station.pacing import NoCatchUp
from hardprobe.station.resume import (
    earlier_segments,
    open_probe_log,
    replay,
    restart_point,
    segment,
)
from hardprobe.station.scenario import Scenario
from hardprobe.station.session import Session, SessionConfig, build_session
from hardprobe.station.session_view import SessionView
from hardprobe.station.sim_station import stop_rendering

#: BLAS threads while a session runs. The planner's matrices are small and Drake steps in the
#: same thread, so a second OpenBLAS thread mostly spins: beside one busy process on the 2-core
#: VM the default raw-steak session took 38.5 and 41.8 s wall (43.1 and 46.4 user CPU s) with
#: one, 49.2 and 43.0 s (55.0 and 49.1) with OpenBLAS's default two, alternating
#: (docs/measurements.md, issue 13 round 6). Held here, so the CLI and the benchmarks that call
#: :func:`run_session` run a session alike.
SESSION_BLAS_THREADS = 1

#: Frames per second of a ``--record`` replay: the arm's motion at 16 fps is a quarter of
#: Meshcat's default 64, and the animation is most of a recording's size.
RECORDING_FPS = 16.0


@dc.dataclass
class SessionOutcome:
    """What a finished (or interrupted) session did, and where its files are."""

    out_dir: Path
    records: list[dict]
    completed: bool
    interrupted: bool
    wall_time: float
    #: Robot (simulated or real) time of this run (s); the summary has the whole session's.
    sim_time: float
    summary: dict
    #: ``fault:<kind>: <message>`` when the real cell stopped the session, else None.
    fault: str | None = None


def _stop_now(session) -> None:
    """The second Ctrl-C: on the real cell the arm halts (the sim has nothing to halt)."""
    halt = getattr(session.station, "halt", None)
    if halt is not None:
        halt("Ctrl-C twice: stopped by the operator")
    print("stopped", flush=True)


def _release(session) -> None:
    """The probing is over: on the real cell the cell process ends (the arm's script stopped)
    before the outputs are written, so no script runs the arm, and no device loop takes CPU
    from the figure, while they are (the sim has nothing to end)."""
    close = getattr(session.station, "close", None)
    if close is not None:
        close()


class _Recorder:
    """The simulator monitor: paces the real cell's simulation (``pace``, a :class:`NoCatchUp`,
    or None), logs each new probe result, draws it, ticks the progress bar; after Ctrl-C
    (``interrupt``) it ends the simulation on the first step with no probe in progress, so no
    new probe starts."""

    def __init__(
        self, session: Session, context, log: ProbeLog, records, progress, view, interrupt, pace
    ):
        self._session = session
        self._pace = pace
        self._interrupt = interrupt
        self._context = context
        self._log = log
        self.records = records
        self._progress = progress
        self._view = view
        self._logged = {r["index"] for r in records}
        self._shown_target = None
        self._raw_shown = False
        station = session.station
        self._q_port = station.GetOutputPort("ur5e.position_measured")
        self._controller_context = session.controller.GetMyContextFromRoot(context)
        self._fault_port = (
            station.GetOutputPort(FAULT_PORT) if station.HasOutputPort(FAULT_PORT) else None
        )

    def __call__(self, root_context) -> EventStatus:
        # Called after every step (2 ms): the controller's state read directly (~3 us), and
        # the monitor's context is the simulator's, the root ``context`` it was made with.
        if self._pace is not None:
            self._pace(root_context)
        result = self._session.controller.last_result(self._controller_context)
        if isinstance(result, ProbeResult) and result.index not in self._logged:
            self.log_result(result, root_context.get_time())
        if self._view is not None:
            self._draw_live(root_context)
        fault = self.fault(root_context)
        if fault:
            return EventStatus.ReachedTermination(self._session.station, fault)
        if self._interrupt.requested and not self.probing(root_context):
            return EventStatus.ReachedTermination(self._session.station, "interrupted")
        return EventStatus.Succeeded()

    def probing(self, root_context) -> bool:
        """A probe is in progress (the controller is not idle) and the cell is healthy."""
        controller = self._session.controller
        status = controller.GetOutputPort("status").Eval(
            controller.GetMyContextFromRoot(root_context)
        )
        return status.mode != "idle" and not self.fault(root_context)

    def log_result(self, result: ProbeResult, t: float) -> None:
        """Appends ``result`` to probes.jsonl (flushed) and shows it, once per index."""
        if result.index in self._logged:
            return
        self._logged.add(result.index)
        q_end = self._q_port.Eval(self._session.station.GetMyContextFromRoot(self._context))
        result = dc.replace(result, extra={**result.extra, "q_end": np.asarray(q_end).tolist()})
        self.records.append(self._log.append(result))
        self._on_probe(result, t)

    def fault(self, root_context) -> str:
        """The station's fault text (empty while healthy, and always on the sim station)."""
        if self._fault_port is None:
            return ""
        station = self._session.station
        return self._fault_port.Eval(station.GetMyContextFromRoot(root_context))

    def _on_probe(self, result: ProbeResult, t: float) -> None:
        if self._progress is not None:
            k = result.hardness_n_per_mm
            self._progress.set_postfix_str(
                f"phase {result.target.phase} {result.target.direction} {result.status}"
                + (f" {k:.3f} N/mm" if math.isfinite(k) else "")
            )
            self._progress.update(1)
        if self._view is not None and result.usable:
            self._view.show_probe(result.index, result.contact_point, t)
            planner = self._session.planner
            hardness_map = planner.GetOutputPort("hardness_map").Eval(
                planner.GetMyContextFromRoot(self._context)
            )
            if hardness_map is not None:
                probed = [
                    r["hardness_n_per_mm"]
                    for r in self.records
                    if usable(r["status"], r["contact_point"], r["hardness_n_per_mm"])
                ]
                self._view.show_map(hardness_map.points, hardness_map.hardness, probed, t)

    def _draw_live(self, root_context) -> None:
        planner = self._session.planner
        state = planner.planner_state(planner.GetMyContextFromRoot(root_context))
        if not self._raw_shown and state.cloud is not None:
            self._view.show_raw_cloud(state.cloud)
            self._raw_shown = True
        target = state.target
        if target is not None and target.index != self._shown_target:
            self._view.show_target(
                target.index, target.point, target.direction, root_context.get_time()
            )
            self._shown_target = target.index


def _one_blas_thread(run: Callable[..., SessionOutcome]) -> Callable[..., SessionOutcome]:
    """``run`` with BLAS held to :data:`SESSION_BLAS_THREADS` threads while it runs."""

    @functools.wraps(run)
    def limited(*args, **kwargs) -> SessionOutcome:
        with threadpool_limits(limits=SESSION_BLAS_THREADS, user_api="blas"):
            return run(*args, **kwargs)

    return limited


@_one_blas_thread
def run_session(
    scenario: Scenario,
    config: SessionConfig,
    out_dir: str | Path,
    *,
    object_name: str,
    meshcat: Meshcat | None = None,
    record: bool = False,
    resume: bool = False,
    progress: bool = True,
    realtime: bool | None = None,
    station: Diagram | Callable[[], Diagram] | None = None,
) -> SessionOutcome:
    """Runs (or resumes) a session and writes its files into ``out_dir``.

    ``station``: as for :func:`~hardprobe.station.session.build_session`. A hardware fault ends
    the run with ``outcome.fault`` set (see the module docstring); it is not raised. BLAS runs
    :data:`SESSION_BLAS_THREADS` threads meanwhile.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    log, records = open_probe_log(out_dir, resume)
    earlier = earlier_segments(out_dir, records) if resume else []
    scenario, logged_t0, start = (
        restart_point(scenario, out_dir, records) if resume else (scenario, None, 0.0)
    )
    total = config.num1 + config.num2
    session = build_session(scenario, config, meshcat, station)
    simulator = Simulator(session.diagram)
    context = simulator.get_mutable_context()
    rate = scenario.load_cell.rate_hz if scenario.driver == "sim" else None
    replay(session, context, records, logged_t0, start, rate)
    context.SetTime(start)
    pace = None
    if realtime if realtime is not None else scenario.driver == "hardware":
        simulator.set_target_realtime_rate(1.0)
        pace = NoCatchUp(simulator)

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=total, initial=len(records), unit="probe", dynamic_ncols=True)
    view = SessionView(meshcat, recording=record) if meshcat is not None else None
    interrupt = Interrupt()
    recorder = _Recorder(session, context, log, records, bar, view, interrupt, pace)
    simulator.set_monitor(recorder)
    if meshcat is not None and record:
        meshcat.StartRecording(
            frames_per_second=RECORDING_FPS, set_visualizations_while_recording=True
        )

    planner_context = session.planner.GetMyContextFromRoot(context)
    done_port = session.planner.GetOutputPort("done")
    time_cap = start + config.max_time_per_probe * (total - len(records) + 1)
    interrupted = False
    fault = ""
    t0 = time.perf_counter()
    with deferred_interrupt(interrupt):
        try:
            simulator.Initialize()
            camera_context = session.camera.GetMyContextFromRoot(context)
            t0_saved, rendering = logged_t0 is not None, scenario.driver == "sim"
            while done_port.Eval(planner_context)[0] < 0.5 and not interrupt.requested:
                if context.get_time() > time_cap:
                    raise RuntimeError(
                        f"the session exceeded {time_cap:.0f} s of robot time "
                        f"({config.max_time_per_probe:.0f} s per probe); see {log.path}"
                    )
                simulator.AdvanceTo(context.get_time() + 0.25)
                cloud = None
                if rendering or not t0_saved:
                    cloud = session.camera.get_output_port().Eval(camera_context)
                if cloud is not None and not t0_saved:
                    write_t0(out_dir / T0_NAME, cloud)
                    t0_saved = True
                if cloud is not None and rendering:
                    stop_rendering(session.station, context)
                    rendering = False
                fault = recorder.fault(context)
                if fault:
                    break
            done = done_port.Eval(planner_context)[0] >= 0.5
            interrupted = interrupt.requested and not fault and not done
            if interrupted:
                finish_current_probe(
                    simulator,
                    lambda: len(recorder.records),
                    lambda: recorder.probing(context),
                    config.protocol.timeout_s,
                )
        except KeyboardInterrupt:  # the second Ctrl-C: the real cell halts the arm now
            interrupted = True
            _stop_now(session)
        finally:
            if bar is not None:
                bar.close()
        interrupt.writing = True
        fault = fault or recorder.fault(context)
        if fault:
            result = fault_result(session, context, fault)
            if result is not None:
                recorder.log_result(result, context.get_time())
        wall = time.perf_counter() - t0
        _release(session)
        if meshcat is not None and record:
            meshcat.StopRecording()
            meshcat.PublishRecording()
            (out_dir / "meshcat.html").write_text(meshcat.StaticHtml())
        completed = not interrupted and not fault and done_port.Eval(planner_context)[0] >= 0.5
        ended = "completed" if completed else "fault" if fault else "interrupted"
        segments = [*earlier, segment(start, context.get_time(), wall, records, ended)]
        summary = write_outputs(
            session, context, out_dir, records, object_name, config, segments, scenario=scenario
        )
        if interrupt.stopped_while_writing:
            _stop_now(session)
    return SessionOutcome(
        out_dir,
        records,
        completed,
        interrupted,
        wall,
        context.get_time() - start,
        summary,
        fault or None,
    )
