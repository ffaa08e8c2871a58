"""Starts a fake controller (and its fake load cell) as a subprocess and talks to it.

Every fake binds its own loopback address 127.0.0.x (the UR ports are fixed), reports events
as JSON lines, and is killed by :meth:`FakeController.close` (use it from a fixture finalizer).
It runs under SCHED_FIFO (:data:`FIFO_PRIORITY`) where the kernel allows it: it stands for a
controller and a transmitter with CPUs of their own, and at normal priority, on two cores
loaded by the session's BLAS threads and other jobs, the Python fake itself missed the
50 ms deadlines of the cell.yaml defaults (a load-cell answer or an RTDE packet late).
"""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

FAKE_UR = Path(__file__).with_name("fake_ur.py")
_hosts = itertools.count(20 + os.getpid() % 100)
FIFO_PRIORITY = 20


def next_loopback() -> str:
    """A loopback address no other fake of this process uses."""
    return f"127.0.0.{next(_hosts) % 230 + 20}"


class FakeController:
    """A running ``fake_ur.py``; ``events`` grows as the fake reports."""

    def __init__(
        self,
        *,
        block: dict | None = None,
        load_cell: str | None = None,
        q0: list[float] | None = None,
        extra: list[str] | None = None,
    ) -> None:
        self.host = next_loopback()
        args = [sys.executable, str(FAKE_UR), "--host", self.host]
        args += ["--fifo-priority", str(FIFO_PRIORITY)]
        if block:
            args += ["--block", json.dumps(block)]
        if load_cell:
            args += ["--load-cell", load_cell]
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

    def named(self, event: str) -> list[dict]:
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
        halted = fake.wait_for("halted", 3.0, after=t_fault - 0.01)
        thread.join(timeout=5.0)
    return halted["t"] - t_fault, errors[0] if errors else None
