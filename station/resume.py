"""Resuming a session: its probe log made whole, its completed probes replayed, and the time
of its earlier segments.

``probes.jsonl`` is the source of truth (docs/design.md §8). Opening a session folder for a
new run refuses a folder that already holds a session. Opening it to resume drops a torn last
line, moves the fault records at its end to ``faults.jsonl`` (their targets are probed again
under the same index) and reads the rest, which :func:`replay` puts into the planner's initial
state, so they are not probed again and the totals stay the same; a folder killed before its
first probe has no log yet and starts over from time 0 (on the logged T0, if any). A resumed
simulation also starts from the logged T0 and the arm's last joints (:func:`restart_point`), so
it probes the targets an uninterrupted one would. :func:`earlier_segments` gives the robot and
wall time of the runs before this one, for ``summary.json``.
"""

from __future__ import annotations

import dataclasses as dc
import json
import math
from pathlib import Path

from hardprobe.perception import ObjectCloud
from hardprobe.probing.faults import is_fault
from hardprobe.session_files import (
    T0_NAME,
    ProbeLog,
    read_probe_log,
    read_t0,
    record_to_result,
    set_aside_faults,
)
from hardprobe.station.scenario import Scenario
from hardprobe.station.session import Session


def open_probe_log(out_dir: Path, resume: bool) -> tuple[ProbeLog, list[dict]]:
    """The session's probe log in ``out_dir`` and the records it already holds."""
    log = ProbeLog(out_dir / "probes.jsonl")
    if not resume:
        if log.path.exists() and log.path.stat().st_size > 0:
            raise ValueError(f"{out_dir} already holds a session; use --resume or another --out")
        return log, []
    if not log.path.exists():
        return log, []
    set_aside_faults(log.path)
    return log, read_probe_log(log.path)


#: A resumed simulation starts this long (s) after its last probe ended: just after, so its
#: periodic events (the planner's, the controller's, the plant's steps) next fire when the
#: uninterrupted session's did after that probe, not at the restart instant itself.
RESTART_AFTER = 1e-9


def restart_point(
    scenario: Scenario, out_dir: Path, records: list[dict]
) -> tuple[Scenario, ObjectCloud | None, float]:
    """Where a resumed simulation starts: (the scenario with the arm at the joints it had at the
    end of the last logged probe (``q_end``), the logged T0 (``t0.npz``), the robot time (s) just
    after that end). From there its next probes start as an uninterrupted session's did, on the same
    cloud and at the same times (the load cell's noise is a function of time). The real cell
    keeps its scenario (the arm is where it is) and captures a new T0 (the object may have been
    moved); so does a folder without them: (scenario, None, 0.0)."""
    path = out_dir / T0_NAME
    if scenario.driver != "sim" or not path.is_file():
        return scenario, None, 0.0
    last = records[-1] if records else {}
    if last.get("q_end") is None or last.get("t_end") is None:
        return scenario, read_t0(path), 0.0
    arm = dc.replace(scenario.arm, initial_q=[float(v) for v in last["q_end"]])
    return dc.replace(scenario, arm=arm), read_t0(path), float(last["t_end"]) + RESTART_AFTER


def replay(
    session: Session,
    context,
    records: list[dict],
    t0: ObjectCloud | None = None,
    start: float = 0.0,
    rate_hz: float | None = None,
) -> None:
    """Puts the completed probes ``records`` into the planner's state in the root ``context``
    (no re-probing), the logged T0 ``t0`` (if any) into the camera's, and, for a simulation
    restarted at robot time ``start`` (s), the load cell's sample count (its noise is indexed by
    it; ``rate_hz`` its sample rate) to the count an uninterrupted run had then."""
    planner = session.planner
    planner.set_results(
        planner.GetMyContextFromRoot(context), [record_to_result(r) for r in records]
    )
    if t0 is not None:
        # From time 0 the camera's capture takes the logged T0 at its usual step, so the planner
        # chooses its first target on the uninterrupted run's step, not one period early.
        camera_context = session.camera.GetMyMutableContextFromRoot(context)
        session.camera.set_cloud(camera_context, t0, captured=start > 0.0)
    if start > 0.0 and rate_hz is not None:
        # The load cell's samples fall at k / rate.
        sensor = session.station.GetSubsystemByName("stylus.force_sensor")
        samples = math.floor(start * rate_hz + 1e-6) + 1
        sensor.set_sample_count(sensor.GetMyMutableContextFromRoot(context), samples)


def probes_done(records: list[dict]) -> int:
    """How many of ``records`` are completed probes (not faults, which are probed again)."""
    return sum(not is_fault(r["status"]) for r in records)


def segment(
    start: float, end: float, wall_time: float | None, records: list[dict], ended: str
) -> dict:
    """One run of a session: its robot (simulated) start and end times and wall time (s, None
    when unknown), the completed probes of the session at its end, and how it ended."""
    return {
        "start_s": start,
        "end_s": end,
        "robot_time_s": end - start,
        "wall_time_s": wall_time,
        "probes_done": probes_done(records),
        "ended": ended,
    }


def _valid_segment(s) -> bool:
    def number(v, none_ok=False):
        if v is None:
            return none_ok
        return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)

    return (
        isinstance(s, dict)
        and all(number(s.get(k)) for k in ("start_s", "end_s", "robot_time_s"))
        and number(s.get("wall_time_s"), none_ok=True)
        and isinstance(s.get("probes_done"), int)
        and isinstance(s.get("ended"), str)
    )


def earlier_segments(out_dir: Path, records: list[dict]) -> list[dict]:
    """The runs of the session in ``out_dir`` before this one, given its ``records``.

    The runs that ended by themselves are in the last ``summary.json``. The probes logged after
    its last run come from runs that were killed (no summary): each is counted from its start
    to the end of its last logged probe, its wall time unknown (None). A run starts where the
    one before it ended (a resumed simulation goes on from there: :func:`restart_point`) or at 0
    (the real cell); killed simulation runs in a row are one entry. A summary that does not
    match the log is not used. When neither shows a run, the one before was killed before its
    first probe: one killed run of no robot time.
    """
    segments: list[dict] = []
    try:
        summary = json.loads((out_dir / "summary.json").read_text())
        listed = summary.get("segments") if isinstance(summary, dict) else None
        if isinstance(listed, list) and all(map(_valid_segment, listed)):
            segments = listed
    except (OSError, ValueError):
        pass
    kept = [r for r in records if not is_fault(r["status"])]
    done = segments[-1]["probes_done"] if segments else 0
    if done > len(kept):
        segments, done = [], 0
    end = segments[-1]["end_s"] if segments else 0.0
    runs: list[tuple[float, list[dict]]] = []
    for r in kept[done:]:
        start = r["t_start"] if r["t_start"] is not None else end
        if not runs or start < end:
            runs.append((end if start >= end else 0.0, []))
        runs[-1][1].append(r)
        end = r["t_end"] if r["t_end"] is not None else end
    if not segments and not runs:
        runs.append((0.0, []))
    for start, run in runs:
        done += len(run)
        ends = [r["t_end"] for r in run if r["t_end"] is not None]
        segments.append(segment(start, max(ends, default=start), None, kept[:done], "killed"))
    return segments
