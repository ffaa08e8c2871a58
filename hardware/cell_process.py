"""The cell process: all device I/O and every safety loop in their own OS process (issue 7).

Why: the session's planner and IK hold the GIL for up to ~1.3 s at a time; device threads in
the Drake process then miss the 20 Hz controller watchdog and the 0.1 s force-sample age. So a
child process (``multiprocessing``, ``spawn`` context) owns the :class:`UrDriver` (supervisor
thread), the :class:`LoadCell` (poll thread) and the :class:`ForceWatchdog` (its thread) and
does nothing else; all of the safety logic stays in those classes.

Child (:func:`serve`): first asks for SCHED_FIFO at ``cell_priority`` (inherited by every
thread it then starts, ur_rtde's included), connects, tares and starts exactly as the station
used to, then its main
thread takes commands from a pipe (``servo`` target + period, ``stop`` kind + message,
``close``) and publishes the newest robot and force samples every :data:`PUBLISH_PERIOD` s to
shared memory (:mod:`hardprobe.hardware.shared_state`, a seqlock: the writer never waits);
the driver publishes its latched fault the moment it latches. If the parent dies (pipe EOF,
or its pid is gone) the child stops the arm (fault ``parent_died``) and exits. It ignores
SIGINT (Ctrl-C in the terminal reaches the whole process group: the session handles it and
still needs the arm to retract); SIGTERM (as ``multiprocessing`` sends a daemonic child when
the parent exits without ``close``) stops the arm (fault ``terminated``) and ends it.

Parent (:class:`CellProcess`): ``start`` spawns the child and waits for it to connect; a
start-up error (wrong IP, closed port, silent peer, missing serial port, tare failure) is
re-raised with its type and message. Then ``sample``, ``force``, ``servo_j``, ``stop``,
``fault`` serve the station's LeafSystems. A monitor thread waits on the child's sentinel:
if the child dies (a crash inside ur_rtde), the parent latches ``cell_process_died`` and
sends the dashboard ``stop`` itself (own socket, timeout); a child that runs but has published
no robot sample for :data:`HUNG_LIMIT` s is ``cell_process_hung``, handled alike. While the
parent is stalled the monitor cannot run either; the controller's RTDE watchdog, no longer
kicked by the dead child, then stops the program within 1/``watchdog_min_frequency`` s.

Length: ~410 lines because the child's loop and the parent's handle share one command and
sample protocol; the shared memory is :mod:`hardprobe.hardware.shared_state`.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import multiprocessing.connection
import os
import select
import signal
import sys
import threading
import time
import warnings

import numpy as np

from hardprobe.hardware.config import HardwareConfig
from hardprobe.hardware.faults import FaultError
from hardprobe.hardware.force_watchdog import ForceWatchdog
from hardprobe.hardware.load_cell import ForceSample, LoadCell
from hardprobe.hardware.shared_state import SharedState
from hardprobe.hardware.ur_driver import (
    LINK_FAULTS,
    RobotSample,
    UrDriver,
    check_joint_target,
    dashboard_stop,
)

#: The child's publish period (s): the robot's RTDE rate, 500 Hz.
PUBLISH_PERIOD = 0.002
#: Most commands the child takes from the pipe per cycle.
MAX_BATCH = 1000
#: Spawning the child and importing numpy and ur_rtde, on top of the connect time limits (s).
SPAWN_ALLOWANCE = 10.0
#: How long ``close`` waits for the child to stop the script and exit (s).
CLOSE_TIMEOUT = 5.0
DASHBOARD_STOP_TIMEOUT = 0.5
#: How long a failed send waits for the monitor to read the gone child's exit status (s).
REAP_TIMEOUT = 1.0
#: A robot sample older than this when the parent reads it (s) means the child is alive but
#: hung (it publishes every PUBLISH_PERIOD): the parent latches ``cell_process_hung``.
HUNG_LIMIT = 0.5


def _picklable(error: BaseException) -> BaseException:
    """``error`` itself if it survives pickling, else a RuntimeError with its text."""
    import pickle

    try:
        return pickle.loads(pickle.dumps(error))
    except Exception:
        return RuntimeError(f"{type(error).__name__}: {error}")


def _publish(shared: SharedState, driver: UrDriver, cell: LoadCell) -> None:
    with contextlib.suppress(FaultError):  # a fault was published when it latched
        shared.write_sample(driver.sample())
    force = cell.peek()
    if force is not None:
        shared.write_force(force)


def _realtime(priority: int) -> str:
    """Switches this process to SCHED_FIFO at ``priority``; "" or why not."""
    if priority == 0:
        return "normal scheduling (cell_priority 0)"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as e:
        return f"no SCHED_FIFO priority {priority} ({e.strerror}): running at normal priority"
    return ""


def serve(config: HardwareConfig, conn, shared: SharedState, parent_pid: int) -> None:
    """The cell process's main function (runs in the child)."""
    scheduling = _realtime(config.cell_priority)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    terminated = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: terminated.set())
    driver = UrDriver(config.robot, on_fault=shared.write_fault)
    cell = watchdog = None
    try:
        try:
            driver.connect()
            cell = LoadCell(config.load_cell)
            cell.tare()
            cell.start()
            watchdog = ForceWatchdog(config.force_watchdog, cell, driver.stop)
            watchdog.start()
            _publish(shared, driver, cell)
        except BaseException as error:
            conn.send(("error", _picklable(error)))
            return
        conn.send(("ready", scheduling))
        _command_loop(conn, shared, driver, cell, parent_pid, terminated)
    finally:
        code = 0
        # The driver stops servoing and the script; the exit below closes its sockets without
        # ur_rtde's destructors (1 s of waiting in all).
        parts = [(watchdog, "stop"), (cell, "close"), (driver, "stop_servoing")]
        if driver.fault is not None and driver.fault.kind in LINK_FAULTS:
            # No ur_rtde call on a dead link, not even its destructors' (they have segfaulted
            # there).
            parts.pop()
        for part, method in parts:
            try:
                if part is not None:
                    getattr(part, method)()
            except Exception as e:  # still close the rest, and still skip the shutdown below
                print(
                    f"hardprobe cell process: {type(part).__name__}.{method}: {e}", file=sys.stderr
                )
                code = 1
        os._exit(code)  # no interpreter shutdown, so no ur_rtde destructor runs


def _command_loop(conn, shared, driver: UrDriver, cell: LoadCell, parent_pid, terminated):
    while True:
        if os.getppid() != parent_pid:
            driver.stop("parent_died", f"the Drake process (pid {parent_pid}) is gone")
            return
        if terminated.is_set():
            driver.stop("terminated", "the cell process got SIGTERM")
            return
        try:
            messages = _pending(conn)
        except (EOFError, OSError):
            driver.stop("parent_died", "the Drake process closed the cell pipe (it exited)")
            return
        servo = None
        for message in messages:
            if message[0] == "close":
                return
            if message[0] == "servo":
                servo = message
            elif message[0] == "stop":
                driver.stop(message[1], message[2])
        if servo is not None:
            with contextlib.suppress(FaultError):  # published; the parent raises it
                driver.servo_j(np.array(servo[1]), servo[2])
        _publish(shared, driver, cell)


def _pending(conn) -> list[tuple]:
    """The commands waiting on the pipe, at most MAX_BATCH (after waiting up to PUBLISH_PERIOD
    for the first).

    Only the newest servo target of a batch is sent: after a stall the parent catches up with
    a burst of them, and the child sends at most one servoJ per cycle instead of the whole burst
    through ur_rtde while its supervisor and cell poll wait."""
    messages = []
    timeout = PUBLISH_PERIOD
    while len(messages) < MAX_BATCH and conn.poll(timeout):
        messages.append(conn.recv())
        timeout = 0.0
    return messages


class CellProcess:
    """The parent's handle on the cell process: what the hardware LeafSystems call.

    ``start()`` connects (in the child); ``sample()``/``force()`` return the newest readings
    (robot :class:`RobotSample`, tared :class:`ForceSample`) and raise the latched fault;
    ``servo_j(q, period)`` and ``stop(kind, message)`` are sent to the child; ``close()``
    stops the script and ends the child (idempotent). As with any ``spawn`` child, a script
    that starts one must guard its entry point with ``if __name__ == "__main__":`` (the child
    imports the main module).
    """

    def __init__(self, config: HardwareConfig) -> None:
        config.validate(complete=True)
        self.config = config
        self._ctx = mp.get_context("spawn")
        self._process = None
        self._conn = None
        self._shared: SharedState | None = None
        self._monitor: threading.Thread | None = None
        #: Set by the monitor once it has read the gone child's exit status (it alone reaps).
        self._reaped = threading.Event()
        self._lock = threading.Lock()
        self._closing = False
        self._died: tuple[FaultError, float] | None = None
        self._last_sample: RobotSample | None = None
        self._last_force: ForceSample | None = None
        #: "" when the child runs under SCHED_FIFO at ``config.cell_priority``, else why not.
        self.scheduling: str | None = None

    # --- life cycle --------------------------------------------------------------------------
    def start(self) -> RobotSample:
        """Spawns the child, which connects the arm and tares and starts the load cell."""
        if self._process is not None:
            raise RuntimeError("CellProcess.start() was already called")
        self._shared = SharedState.allocate(self._ctx)
        self._conn, child_conn = self._ctx.Pipe()
        self._process = self._ctx.Process(
            target=serve,
            args=(self.config, child_conn, self._shared, os.getpid()),
            name="hardprobe-cell",
            daemon=True,
        )
        self._process.start()
        child_conn.close()
        try:
            self._wait_ready()
        except BaseException:
            self.close()
            raise
        self._monitor = threading.Thread(target=self._watch, name="cell-monitor", daemon=True)
        self._monitor.start()
        return self.sample()

    def _wait_ready(self) -> None:
        c = self.config
        limit = (
            SPAWN_ALLOWANCE
            + 3 * c.robot.connect_timeout
            + c.load_cell.tare_samples * c.load_cell.timeout * 1.5
        )
        if not self._conn.poll(limit):
            raise ConnectionError(
                f"UR controller {c.robot.ip}: the cell process did not connect within {limit:.0f} s"
            )
        try:
            status, detail = self._conn.recv()
        except EOFError:
            self._process.join(timeout=CLOSE_TIMEOUT)
            raise ConnectionError(
                f"UR controller {c.robot.ip}: the cell process died while connecting"
                f" ({self._exit_text()})"
            ) from None
        if status == "error":
            self._process.join(timeout=CLOSE_TIMEOUT)
            raise detail
        self.scheduling = detail
        if detail and c.cell_priority:
            warnings.warn(f"the cell process has {detail}", RuntimeWarning, stacklevel=3)

    def close(self) -> None:
        """Asks the child to stop servoing and disconnect; kills it if it does not end."""
        if self._process is None or self._closing:
            return
        self._closing = True
        # A child that no longer reads its pipe (wedged, stopped) must not hang the close: the
        # request is sent only if the pipe takes it at once; else the child is killed below.
        with contextlib.suppress(OSError):  # the child may be gone already
            if self._writable(0.1):
                self._conn.send(("close",))
        self._process.join(timeout=CLOSE_TIMEOUT)
        if self._process.exitcode is None:
            self._process.kill()
            self._process.join(timeout=CLOSE_TIMEOUT)
        self._conn.close()
        if self._monitor is not None:
            self._monitor.join(timeout=1.0)

    # --- the child's death -------------------------------------------------------------------
    def _exit_text(self) -> str:
        code = self._process.exitcode
        if code is None:
            return "still running"
        if code < 0:
            return f"killed by {signal.Signals(-code).name}"
        return f"exit code {code}"

    def _watch(self) -> None:
        """The monitor thread, the only one that reaps the child while it runs. The sentinel is
        ready when the kernel has closed the child's files, before its exit status can be read
        (``exitcode`` right after the sentinel read None in 17 of 30 SIGKILLs of a 200 MB child
        here), so it waits for the status, then latches. A second thread reading ``exitcode``
        (a ``waitpid``) races it: the loser's ``waitpid`` finds no child and reads None, and a
        failed send raised BrokenPipeError, not ``cell_process_died`` (one ``make test`` run)."""
        multiprocessing.connection.wait([self._process.sentinel])
        self._process.join()
        self._reaped.set()
        self._check_alive()

    def _check_alive(self) -> None:
        """Latches ``cell_process_died`` and stops the arm over the dashboard if it died."""
        if self._closing or not self._reaped.is_set():
            return
        self._latch_here(
            "cell_process_died", f"the cell process ended unexpectedly ({self._exit_text()})"
        )

    def _check_fresh(self, sample: RobotSample | None) -> None:
        """Latches ``cell_process_hung`` when the child has stopped publishing."""
        if self._closing or sample is None or self._latched() is not None:
            return
        age = time.monotonic() - sample.host_time
        if age > HUNG_LIMIT:
            self._latch_here(
                "cell_process_hung",
                f"the cell process has published nothing for {age * 1e3:.0f} ms (limit "
                f"{HUNG_LIMIT * 1e3:.0f} ms) though it runs",
            )

    def _latch_here(self, kind: str, message: str) -> None:
        """The parent's own fault (the child cannot latch it): first one wins, then the
        dashboard ``stop`` (own socket, timeout)."""
        with self._lock:
            if self._died is not None:
                return
            self._died = (
                FaultError(kind, f"{message}; the arm was stopped over the dashboard"),
                time.monotonic(),
            )
        dashboard_stop(self.config.robot.ip, timeout=DASHBOARD_STOP_TIMEOUT)

    # --- the station's calls ---------------------------------------------------------------
    @property
    def pid(self) -> int | None:
        """The child's process id (None before ``start``)."""
        return None if self._process is None else self._process.pid

    @property
    def exit_code(self) -> int | None:
        """The child's exit code (0 after a clean ``close``; -N if killed by signal N), or
        None while it runs. Read once the monitor has reaped the child (or ``close`` has): a
        ``waitpid`` here would race the monitor's (:meth:`_watch`)."""
        if self._process is None or not (self._reaped.is_set() or self._closing):
            return None
        return self._process.exitcode

    def _latched(self) -> tuple[FaultError, float] | None:
        if self._shared is None:
            return None
        faults = [f for f in (self._shared.read_fault(), self._died) if f is not None]
        return min(faults, key=lambda f: f[1], default=None)

    @property
    def fault(self) -> FaultError | None:
        """The earliest fault, the child's latched one or the parent's own
        (``cell_process_died``, ``cell_process_hung``), or None."""
        latched = self._latched()
        return None if latched is None else latched[0]

    @property
    def fault_time(self) -> float | None:
        """When the fault latched (time.monotonic, s; system-wide, so comparable across
        processes), or None."""
        latched = self._latched()
        return None if latched is None else latched[1]

    def _raise_fault(self) -> None:
        if self._process is None:
            raise RuntimeError("CellProcess.start() has not been called")
        self._check_alive()
        fault = self.fault
        if fault is not None:
            raise fault

    def sample(self) -> RobotSample:
        """The newest robot reading; raises the latched :class:`FaultError`."""
        self._raise_fault()
        sample = self._shared.read_sample()
        self._last_sample = sample if sample is not None else self._last_sample
        self._check_fresh(self._last_sample)
        self._raise_fault()
        return self._last_sample

    def force(self) -> ForceSample:
        """The newest tared force reading; raises the latched :class:`FaultError`."""
        self._raise_fault()
        sample = self._shared.read_force()
        self._last_force = sample if sample is not None else self._last_force
        return self._last_force

    def servo_j(self, q, period: float) -> None:
        """Sends a servoJ target ``q`` (rad, ur_rtde order) for ``period`` s to the child,
        whose driver limits the step; a bad target is a ValueError, a fault is raised."""
        q = check_joint_target(q)
        if not period > 0:
            raise ValueError(f"servo_j needs a period > 0 s, got {period}")
        self._raise_fault()
        self._send(("servo", q.tolist(), float(period)))

    def stop(self, kind: str, message: str) -> None:
        """Asks the child to stop the arm now and latch fault ``kind`` (user, session)."""
        self._send(("stop", kind, message))

    def _writable(self, timeout: float) -> bool:
        """Whether the pipe to the child takes a command now (waits up to ``timeout`` s). The
        child reads it every PUBLISH_PERIOD; a full pipe means it has stopped reading, and a
        blocking send would hang this process (the Drake loop, or ``close``) with it."""
        return bool(select.select([], [self._conn.fileno()], [], timeout)[1])

    def _send(self, message: tuple) -> None:
        if not self._writable(HUNG_LIMIT):
            self._latch_here(
                "cell_process_hung",
                f"the cell process has read no command for {HUNG_LIMIT * 1e3:.0f} ms (its pipe is"
                " full) though it runs",
            )
            self._raise_fault()
        try:
            self._conn.send(message)
        except OSError:  # the child's end of the pipe is closed: it is gone or going
            if self._closing:
                raise
            self._reaped.wait(REAP_TIMEOUT)
            self._raise_fault()  # it checks the child first
            self._latch_here(
                "cell_process_died",
                "the cell process closed its end of the command pipe (no exit status yet)",
            )
            self._raise_fault()
