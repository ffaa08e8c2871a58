"""Starts a fake controller (and its fake load cell) as a subprocess and talks to it; writes the
hardware settings of a fake cell from the template; measures how late the machine runs things.

Every fake binds its own loopback address 127.0.0.x (the UR ports are fixed), reports events
as JSON lines, and is killed by :meth:`FakeController.close` (use it from a fixture finalizer).
It runs under SCHED_FIFO (:data:`FIFO_PRIORITY`) where the kernel allows it: it stands for a
controller and a transmitter with CPUs of their own, and at normal priority, on two cores
loaded by the session's BLAS threads and other jobs, the Python fake itself missed the
50 ms deadlines of the cell.yaml defaults (a load-cell answer or an RTDE packet late).

Real time on this machine (:class:`StallMonitor`): a 1 ms SCHED_FIFO sleep loop on each CPU
still sees gaps of ~100 ms, several a second when the machine is busy, aligned to 100 ms
boundaries, with 4-26 % "steal" in vmstat: the host's CPU quota freezes the whole VM until its
next 100 ms period. No priority inside the VM helps, so a deadline under 100 ms cannot hold
here. The default tier therefore runs the safety tests with :data:`TOLERANT` timings (every
deadline 0.5 s or more) and bounds the halts by the deadline plus the longest stall the
monitor saw in the measured interval; the ``realtime`` tier (``pytest -m realtime``) runs them
with the cell.yaml timings, for a machine with CPUs of its own.
"""

from __future__ import annotations

import contextlib
import fcntl
import itertools
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from hardprobe.hardware.config import HardwareConfig, load_hardware_config

CELL_YAML = Path(__file__).parents[2] / "hardware" / "cell.yaml"
#: The camera pose (W; x, y, z in m, roll, pitch, yaw in rad) the fake cells' captures use.
X_WC = [0.5, 0.0, 0.45, 0.0, 0.0, 0.0]
#: Stands in for a rotated pose in the dumped tree (``yaml.safe_dump`` writes no ``!Rpy`` tag).
_POSE = "__X_WC__"
#: Timings of the default tier (see the module docstring): each deadline at least 5 of the
#: host's 100 ms quota periods. The safety behaviours are the same; only the deadlines differ.
TOLERANT = {
    "robot.stale_timeout": 0.5,
    "robot.watchdog_min_frequency": 2.0,
    "load_cell.timeout": 0.5,
    "load_cell.min_rate_hz": 5.0,
    "force_watchdog.max_sample_age": 1.0,
}
#: The tiers a real-time test runs in: ``tolerant`` by default, ``realtime`` (the cell.yaml
#: timings) only with ``-m realtime``.
TIERS = [
    pytest.param(TOLERANT, id="tolerant"),
    pytest.param({}, id="realtime", marks=pytest.mark.realtime),
]

FAKE_UR = Path(__file__).with_name("fake_ur.py")
FIFO_PRIORITY = 20
#: Loopback addresses 127.0.0.20-249; a test process claims one with an flock on a file here
#: and holds it until it exits, so two test processes at once (pytest-xdist workers, two
#: suites) never start fakes on, or probe for "nothing listens" at, the same address.
_LOOPBACKS = range(20, 250)
_LOCK_DIR = Path(tempfile.gettempdir()) / "hardprobe-fake-loopback"
_hosts = itertools.count(os.getpid() % len(_LOOPBACKS))
_claimed: dict[str, int] = {}  # host -> the file descriptor holding its lock


def _claim(host: str) -> bool:
    """Whether this process holds ``host`` now (it claims it if no other process has)."""
    if host in _claimed:
        return True
    _LOCK_DIR.mkdir(exist_ok=True)
    fd = os.open(_LOCK_DIR / host, os.O_CREAT | os.O_WRONLY, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return False
    _claimed[host] = fd
    return True


def next_loopback() -> str:
    """The next loopback address of this process's cycle through the ones no other test
    process holds (an address comes round again only after every other one of this process)."""
    for _ in _LOOPBACKS:
        host = f"127.0.0.{_LOOPBACKS[next(_hosts) % len(_LOOPBACKS)]}"
        if _claim(host):
            return host
    raise RuntimeError(f"all {len(_LOOPBACKS)} loopback addresses are held by other test processes")


class FakeController:
    """A running ``fake_ur.py``; ``events`` grows as the fake reports."""

    def __init__(
        self,
        *,
        block: dict | None = None,
        load_cell: str | None = None,
        cell_transport: str = "pty",
        q0: list[float] | None = None,
        extra: list[str] | None = None,
    ) -> None:
        self.host = next_loopback()
        args = [sys.executable, str(FAKE_UR), "--host", self.host]
        args += ["--fifo-priority", str(FIFO_PRIORITY)]
        if block:
            args += ["--block", json.dumps(block)]
        if load_cell:
            args += ["--load-cell", load_cell, "--cell-transport", cell_transport]
        if q0 is not None:
            args += ["--q0", json.dumps(q0)]
        args += extra or []
        self.events: list[dict] = []
        self._cond = threading.Condition()
        self.proc = subprocess.Popen(
            args, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1
        )
        threading.Thread(target=self._read, daemon=True).start()
        ready = self.wait_for("ready", timeout=10.0)
        self.cell_port: str | None = ready.get("cell_port")
        #: "" when the fake runs under SCHED_FIFO, else why it does not.
        self.realtime: str = ready["realtime"]

    def _read(self) -> None:
        for line in self.proc.stdout:
            with self._cond:
                self.events.append(json.loads(line))
                self._cond.notify_all()

    def wait_for(self, event: str, timeout: float, where=lambda e: True, after: float = 0.0):
        """The first event named ``event`` (stamped after ``after``) matching ``where``."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                for e in self.events:
                    if e["event"] == event and e["t"] >= after and where(e):
                        return e
                left = deadline - time.monotonic()
                if left <= 0 or self.proc.poll() is not None:
                    raise TimeoutError(f"fake at {self.host}: no {event!r} event in {timeout} s")
                self._cond.wait(left)

    def halted_after(self, after: float, timeout: float) -> dict:
        """The ``halted`` event of the rest the arm is in from ``after`` (time.monotonic) on:
        the first one stamped after it or, when the arm was already at rest then, the last one
        before it (a servoJ stream that pauses under load can let the arm settle on its last
        target, below the fake's STILL, before a fault or halt lands). Whether the arm stayed
        at rest is the caller's to check."""
        deadline = time.monotonic() + timeout
        while True:
            if self.proc.poll() is None:
                self.state()  # every event emitted before this is read (see named)
            with self._cond:
                motion = [e for e in self.events if e["event"] in ("moving", "halted")]
            later = [e for e in motion if e["t"] >= after]
            halted = [e for e in later if e["event"] == "halted"]
            if halted:
                return halted[0]
            if not later and motion and motion[-1]["event"] == "halted":
                return motion[-1]
            if time.monotonic() > deadline or self.proc.poll() is not None:
                what = "did not halt" if motion else "never moved, so never halted,"
                raise TimeoutError(f"fake at {self.host}: the arm {what} in {timeout} s")
            time.sleep(0.01)

    def named(self, event: str) -> list[dict]:
        """Every event named ``event`` the fake emitted before this call. A live fake is asked
        for its state first: it writes its events in the order it emits them, so once that
        answer is read every earlier event is too (without it, an event of a moment ago could
        still be in the pipe: a test found no ``program_started`` 2 times in 12)."""
        if self.proc.poll() is None:
            self.state()
        with self._cond:
            return [e for e in self.events if e["event"] == event]

    def send(self, **msg) -> None:
        self.proc.stdin.write(json.dumps(msg) + "\n")
        self.proc.stdin.flush()

    def fault(self, kind: str) -> float:
        """Injects a fault now; returns its time (time.monotonic, as the fake stamped it).
        (For a delayed one, ``send(cmd="fault", kind=..., delay=...)``.)"""
        t = time.monotonic()
        self.send(cmd="fault", kind=kind)
        return self.wait_for("fault", 5.0, where=lambda e: e["kind"] == kind, after=t)["t"]

    def state(self) -> dict:
        t = time.monotonic()
        self.send(cmd="state")
        return self.wait_for("state", 5.0, after=t)

    def close(self) -> None:
        if self.proc.poll() is None:
            with contextlib.suppress(OSError, ValueError):
                self.send(cmd="quit")
            try:
                self.proc.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5.0)


@contextlib.contextmanager
def time_limit(seconds: int):
    """Fails the enclosed block with TimeoutError after ``seconds`` (SIGALRM, main thread)."""

    def on_alarm(signum, frame):
        raise TimeoutError(f"test exceeded its {seconds} s limit")

    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def servo_until_fault(device, q, errors: list, period: float) -> threading.Thread:
    """A thread servoing joint 0 of ``device`` (a UrDriver or a CellProcess) at 0.2 rad/s from
    ``q`` (changed in place) until it raises a fault, which is appended to ``errors``."""
    from hardprobe.hardware.faults import FaultError

    def loop():
        while True:
            q[0] += 0.2 * period
            try:
                device.servo_j(q, period)
            except FaultError as e:
                errors.append(e)
                return
            time.sleep(period)

    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    return thread


def servo_and_inject(fake, device, kind: str, q0, period: float) -> tuple[float, object | None]:
    """Servos ``device`` from ``q0`` (:func:`servo_until_fault`), injects fault ``kind`` into
    the fake once it moves, and waits for the arm to halt: (seconds from the injection to the
    halt, the first FaultError the device raised or None)."""
    errors: list = []
    with time_limit(20):
        thread = servo_until_fault(device, np.array(q0, dtype=float), errors, period)
        fake.wait_for("moving", 2.0)
        time.sleep(0.2)
        t_fault = fake.fault(kind)
        halted = fake.halted_after(t_fault - 0.01, 3.0)
        thread.join(timeout=5.0)
    return halted["t"] - t_fault, errors[0] if errors else None


def cell_yaml(host: str, cell_port: str, *, protocol: str = "ascii", capture=None,
              timings: dict | None = None, probe_protocol: dict | None = None,
              **settings) -> str:  # fmt: skip
    """The scenario text of a fake cell: the template hardware/cell.yaml with its blanks filled
    (``host``, ``cell_port``, :data:`X_WC`), the fake transmitter's sign (-1), ``capture`` as the
    replayed cloud, ``probe_protocol`` as its ``protocol:`` section (None: the template's), then
    ``timings`` and ``settings`` ({"robot.stale_timeout": 0.1, ...}; keyword form
    ``robot__stale_timeout=0.1``) over it."""
    tree = yaml.safe_load(CELL_YAML.read_text())
    hardware = tree["hardware"]
    if probe_protocol is not None:
        hardware["protocol"] = dict(probe_protocol)
    hardware["robot"]["ip"] = host
    hardware["load_cell"].update(port=cell_port, protocol=protocol, sign=-1.0)
    pose = list(X_WC)
    if capture is not None:
        hardware["camera"]["file"] = str(capture)
    changes = {**(timings or {}), **{k.replace("__", "."): v for k, v in settings.items()}}
    pose = changes.pop("camera.X_WC", pose)
    for key, value in changes.items():
        section, _, name = key.rpartition(".")
        (hardware[section] if section else hardware)[name] = value
    # camera.X_WC is given as 6 numbers (m, rad) and written as the Transform the file takes;
    # without a rotation it stays plain YAML that yaml.safe_load reads back.
    rotated = any(pose[3:])
    hardware["camera"]["X_WC"] = _POSE if rotated else {"translation": list(pose[:3])}
    text = yaml.safe_dump(tree, sort_keys=False)
    degrees = [float(np.rad2deg(v)) for v in pose[3:]]
    return text.replace(
        _POSE, f"{{translation: {list(pose[:3])}, rotation: !Rpy {{deg: {degrees}}}}}"
    )


def cell_config(host: str, cell_port: str, **kw) -> HardwareConfig:
    """The HardwareConfig of :func:`cell_yaml` (same arguments), loaded and checked."""
    return load_hardware_config(data=cell_yaml(host, cell_port, **kw))


STALL_LOOP = """
import os, sys, time
if sys.argv[1] != "any":
    os.sched_setaffinity(0, {int(sys.argv[1])})
if int(sys.argv[2]):
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(sys.argv[2])))
    except OSError:
        pass
print("ready", flush=True)
prev = time.monotonic()
while True:
    time.sleep(0.001)
    now = time.monotonic()
    if now - prev > 0.006:
        print(f"{prev:.6f} {now:.6f}", flush=True)
    prev = now
"""


class StallMonitor:
    """How late this machine runs things: a 1 ms sleep loop under SCHED_FIFO on each CPU (a
    priority above the fakes and the cell process) and one at normal priority (as this test
    process runs) record every gap over 5 ms. A deadline measured from ``t0`` to ``t1`` can
    have been missed by :meth:`worst` ``(t0, t1)`` more than the code under test took."""

    def __init__(self) -> None:
        self._gaps: dict[bool, list[tuple[float, float]]] = {True: [], False: []}
        self._lock = threading.Lock()
        self._procs = []
        self._ready = threading.Semaphore(0)
        loops = [(str(cpu), FIFO_PRIORITY + 10) for cpu in sorted(os.sched_getaffinity(0))]
        for cpu, priority in [*loops, ("any", 0)]:
            proc = subprocess.Popen(
                [sys.executable, "-c", STALL_LOOP, cpu, str(priority)],
                stdout=subprocess.PIPE,
                text=True,
            )
            self._procs.append(proc)
            threading.Thread(target=self._read, args=(proc, priority > 0), daemon=True).start()
        for _ in self._procs:  # measuring from the start: a stall before it would be missed
            if not self._ready.acquire(timeout=30.0):
                raise TimeoutError("a StallMonitor loop did not start within 30 s")

    def _read(self, proc, realtime: bool) -> None:
        for line in proc.stdout:
            if line.startswith("ready"):
                self._ready.release()
                continue
            start, end = (float(v) for v in line.split())
            with self._lock:
                self._gaps[realtime].append((start, end))

    def worst(self, t0: float, t1: float, normal: bool = False) -> float:
        """The longest stall (s) of a real-time loop (with ``normal``, of the normal-priority
        loop too) overlapping [t0, t1] (time.monotonic), 0 if none. Waits 10 ms first, so a
        stall that ends just after t1 is reported."""
        time.sleep(0.01)
        with self._lock:
            gaps = self._gaps[True] + (self._gaps[False] if normal else [])
            return max((e - s for s, e in gaps if s < t1 and e > t0), default=0.0)

    def close(self) -> None:
        for proc in self._procs:
            proc.kill()
            proc.wait(timeout=5.0)


def hold_gil(seconds: float) -> float:
    """Holds this process's GIL for ``seconds`` (a pure-Python loop with the switch interval
    raised past it, as a long C++ IK call or a Cholesky holding the GIL would); returns the
    longest gap (s) a 1 ms ticker thread of this process saw, proof that nothing else ran."""
    ticks: list[float] = []
    done = threading.Event()

    def tick():
        while not done.is_set():
            ticks.append(time.monotonic())
            time.sleep(0.001)

    ticker = threading.Thread(target=tick, daemon=True)
    ticker.start()
    time.sleep(0.05)
    old = sys.getswitchinterval()
    sys.setswitchinterval(seconds + 1.0)
    try:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            pass
    finally:
        sys.setswitchinterval(old)
    time.sleep(0.05)
    done.set()
    ticker.join()
    return float(np.max(np.diff(ticks)))
