"""The UR5e over ``ur_rtde``: guarded connection, a supervisor thread, servoJ and safe stops.

Facts this follows (docs/design.md §7): the ``ur_rtde`` constructors hold the GIL and block forever
on a silent peer, so :func:`probe_controller` first checks every port with a timeout and a
real handshake (the dashboard greeting, an RTDE protocol-version reply). After a link drop
``getActualQ()`` keeps returning the last values, so the supervisor checks ``isConnected()``
and that the controller ``timestamp`` advances, every cycle. A protective or emergency stop is
reported, never unlocked. The stop of last resort is the controller-side RTDE input watchdog
configured at connect: once the driver faults it stops writing, and the controller stops the
program within 1/``watchdog_min_frequency`` s. ``ur_rtde`` calls that wait for the controller
(stopJ, servoStop) are only made while the link is healthy; otherwise the driver sends the
dashboard ``stop`` over its own socket with a timeout. Once the link has failed the driver
makes no further ``ur_rtde`` call at all: ``ur_rtde`` 1.6.5 has segfaulted when a call
(which reconnects the control interface by itself) raced its reconnect after a link drop.

The driver runs inside the cell process (:mod:`hardprobe.hardware.cell_process`), whose only
job is the device I/O and the safety loops, so the session's planning cannot starve it.
"""

from __future__ import annotations

import collections
import ipaddress
import math
import socket
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hardprobe.hardware.config import RobotConfig
from hardprobe.hardware.faults import FaultError

DASHBOARD_PORT, SCRIPT_PORT, RTDE_PORT = 29999, 30003, 30004
RUNTIME_PLAYING = 2
SAFETY_BIT_PROTECTIVE, SAFETY_BIT_EMERGENCY = 2, 7
SAFETY_BITS_EMERGENCY = (1 << 5) | (1 << 6) | (1 << 7)  # system, robot, any emergency stop
RECEIVE_VARIABLES = [
    "timestamp",
    "actual_q",
    "actual_qd",
    "robot_mode",
    "safety_mode",
    "safety_status_bits",
    "runtime_state",
    "robot_status_bits",
]
#: Faults after which the RTDE link counts as dead: no ur_rtde call is made any more.
LINK_FAULTS = ("link_lost", "stale_data")
#: Time a commanded stop may take beyond the deceleration itself before the dashboard stop (s).
HALT_MARGIN = 0.3


@dataclass(frozen=True)
class RobotSample:
    """One reading of the controller: ``host_time`` (time.monotonic, s), controller
    ``timestamp`` (s since its start), joint positions ``q`` (rad) and velocities ``qd``."""

    host_time: float
    timestamp: float
    q: np.ndarray
    qd: np.ndarray
    safety_status_bits: int
    runtime_state: int


def check_joint_target(q) -> np.ndarray:
    """``q`` as 6 finite joint positions (rad); a ValueError otherwise."""
    q = np.asarray(q, float).reshape(-1)
    if q.shape != (6,) or not np.all(np.isfinite(q)):
        raise ValueError(f"servo_j needs 6 finite joint positions, got {q}")
    return q


def _recv_until(sock: socket.socket, n: int, deadline: float) -> bytes:
    data = b""
    while len(data) < n:
        sock.settimeout(max(1e-3, deadline - time.monotonic()))
        chunk = sock.recv(n - len(data))
        if not chunk:
            raise ConnectionError("closed by the peer")
        data += chunk
    return data


def probe_controller(ip: str, timeout: float) -> None:
    """Checks that a live UR controller answers at ``ip`` within ``timeout`` s per port.

    Raises ValueError for a malformed address and ConnectionError (with the port and the
    reason) when a port is closed, unreachable or accepts but stays silent.
    """
    try:
        ipaddress.ip_address(ip)
    except ValueError:
        raise ValueError(f"robot ip {ip!r} is not an IPv4/IPv6 address") from None
    names = {DASHBOARD_PORT: "dashboard", SCRIPT_PORT: "script", RTDE_PORT: "RTDE"}
    for port, name in names.items():
        deadline = time.monotonic() + timeout
        try:
            with socket.create_connection((ip, port), timeout=timeout) as s:
                if port == DASHBOARD_PORT:
                    greeting = b""
                    while b"\n" not in greeting:
                        greeting += _recv_until(s, 1, deadline)
                    if b"Dashboard" not in greeting:
                        raise ConnectionError(f"unexpected greeting {greeting!r}")
                elif port == RTDE_PORT:
                    s.sendall(struct.pack(">HBH", 5, ord("V"), 2))
                    size, kind = struct.unpack(">HB", _recv_until(s, 3, deadline))
                    body = _recv_until(s, size - 3, deadline)
                    if chr(kind) != "V" or not body or body[0] != 1:
                        raise ConnectionError("the controller refused RTDE protocol version 2")
        except TimeoutError:
            raise ConnectionError(
                f"UR controller {ip}: the {name} port {port} did not answer within {timeout} s"
                " (wrong robot ip, firewall, or a hung controller)"
            ) from None
        except OSError as e:
            raise ConnectionError(
                f"UR controller {ip}: cannot use the {name} port {port}: {e.strerror or e}"
                " (check robot ip, network cable, and that the robot is powered on)"
            ) from None


def dashboard_stop(ip: str, timeout: float) -> bool:
    """Sends the dashboard ``stop`` (stops the program and the arm) with a timeout.

    Own socket, never ur_rtde's client, so a hung controller cannot block the caller. Returns
    True when the controller confirmed.
    """
    try:
        deadline = time.monotonic() + timeout
        with socket.create_connection((ip, DASHBOARD_PORT), timeout=timeout) as s:
            reply = b""
            while reply.count(b"\n") < 1:
                reply += _recv_until(s, 1, deadline)
            s.sendall(b"stop\n")
            reply = b""
            while b"\n" not in reply:
                reply += _recv_until(s, 1, deadline)
            return reply.strip().lower().startswith(b"stopped")
    except OSError:
        return False


class PacketLag:
    """How late the newest controller packet is (s), the measure of ``stale_data``.

    Each packet's host-minus-controller clock offset (host ``time.monotonic()`` at the read
    minus the controller's timestamp) is its link latency plus the clocks' difference; the
    smallest offset of the last ``window`` s is the freshest packet's. The lag is the newest
    offset above it: it grows at 1 s/s while the timestamp stands still and as fast as a backlog
    builds while the timestamp advances late, up to what it fell behind within one ``window``
    (a stream that falls behind at r s a second reads at most r ``window`` late). ``window`` is
    long beside any stale timeout and short beside the clocks' drift (100 ppm is 1 ms in 10 s).
    """

    def __init__(self, window: float = 10.0) -> None:
        self.window = window
        self._offsets: collections.deque[tuple[float, float]] = collections.deque()
        self._newest = math.inf

    def update(self, now: float, timestamp: float) -> None:
        """A packet of controller ``timestamp`` (s) read at host time ``now`` (s)."""
        offset = now - timestamp
        window = self._offsets
        while window and window[-1][1] >= offset:
            window.pop()
        window.append((now, offset))
        while window[0][0] < now - self.window:
            window.popleft()
        self._newest = timestamp

    def lag(self, now: float) -> float:
        """s the newest packet is behind the freshest of the window at host time ``now`` (s);
        infinite before the first packet."""
        if not self._offsets:
            return math.inf
        return now - self._newest - self._offsets[0][1]


class UrDriver:
    """The UR5e as the station sees it: ``connect``, ``sample``, ``servo_j``, ``stop``, ``close``.

    A supervisor thread reads the controller at ``supervisor_rate``, checks link, freshness
    and safety state, kicks the controller watchdog while all is well, and on the first fault
    stops the arm and latches the fault: every later motion call raises :class:`FaultError`.
    ``on_fault(fault, time)`` is called once, under the driver's lock, when the fault latches
    (the cell process publishes it from there at once).
    """

    def __init__(
        self,
        config: RobotConfig,
        on_fault: Callable[[FaultError, float], None] | None = None,
    ) -> None:
        config.validate(complete=True)
        self.config = config
        self._on_fault = on_fault
        self._lock = threading.RLock()
        self._receive = None
        self._control = None
        self._fault: FaultError | None = None
        self._sample: RobotSample | None = None
        self._lag = PacketLag()
        self._last_target: np.ndarray | None = None
        self._last_servo_time = 0.0
        self._running = False
        self._thread: threading.Thread | None = None
        self.fault_time: float | None = None

    # --- connection ----------------------------------------------------------------------------
    def connect(self) -> RobotSample:
        """Probes the ports, connects both interfaces, sets TCP, payload and the watchdog."""
        try:
            import rtde_control
            import rtde_receive
        except ModuleNotFoundError:
            raise RuntimeError(
                "ur_rtde is not installed (it has no wheel for Python 3.13): "
                "the real cell needs Python 3.11 or 3.12"
            ) from None

        c = self.config
        probe_controller(c.ip, c.connect_timeout)
        try:
            self._receive = rtde_receive.RTDEReceiveInterface(
                c.ip, c.rtde_frequency, RECEIVE_VARIABLES
            )
            self._control = rtde_control.RTDEControlInterface(c.ip, c.rtde_frequency)
            ok = self._control.setTcp(list(c.tcp)) and self._control.setPayload(
                c.payload_mass, list(c.payload_cog)
            )
            if not (ok and self._control.setWatchdog(c.watchdog_min_frequency)):
                raise ConnectionError(
                    f"UR controller {c.ip}: setting TCP, payload or watchdog failed"
                )
            sample = self._read()
            self._check(sample)
        except BaseException:
            self.close()
            raise
        self._running = True
        self._thread = threading.Thread(target=self._supervise, name="ur-supervisor", daemon=True)
        self._thread.start()
        return sample

    def stop_servoing(self) -> None:
        """Stops the supervisor and, if the link is healthy, servoing and the control script.
        The interfaces stay connected: :meth:`close` disconnects, or the cell process exits
        (the kernel closes ur_rtde's sockets; its destructors would wait 0.5 s each, holding
        the GIL)."""
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        with self._lock:
            if self._control is not None and self._fault is None and self._link_healthy():
                self._control.servoStop(self.config.stop_deceleration)
                self._control.stopScript()

    def close(self) -> None:
        """:meth:`stop_servoing`, then disconnects.

        After a link fault, dropping the interfaces runs ur_rtde's destructors on the dead
        link, which has segfaulted: the cell process skips ``close`` then and exits instead.
        """
        self.stop_servoing()
        with self._lock:
            # ur_rtde's destructors disconnect (each waits 0.5 s); an explicit disconnect()
            # before them would wait twice.
            self._control = self._receive = None

    # --- reading and checking ---------------------------------------------------------------
    def _read(self) -> RobotSample:
        """One reading. Each ur_rtde getter reads the newest packet, so a packet can land
        between two of them: the runtime state is read before the safety bits, so that a stop
        which paused the program (a protective or emergency stop does both in one packet) is
        never seen as the program alone (it was named ``program_not_running`` under load)."""
        r = self._receive
        now = time.monotonic()
        runtime_state = int(r.getRuntimeState())
        sample = RobotSample(
            host_time=now,
            timestamp=r.getTimestamp(),
            q=np.array(r.getActualQ(), float),
            qd=np.array(r.getActualQd(), float),
            safety_status_bits=int(r.getSafetyStatusBits()),
            runtime_state=runtime_state,
        )
        self._sample = sample
        self._lag.update(now, sample.timestamp)
        return sample

    def _link_healthy(self) -> bool:
        return (
            self._receive is not None
            and self._receive.isConnected()
            and self._control.isConnected()
            and self._lag.lag(time.monotonic()) <= self.config.stale_timeout
        )

    def _check(self, s: RobotSample) -> None:
        c = self.config
        if not (self._receive.isConnected() and self._control.isConnected()):
            raise FaultError("link_lost", f"the RTDE connection to {c.ip} is closed")
        lag = self._lag.lag(s.host_time)
        if lag > c.stale_timeout:
            raise FaultError(
                "stale_data",
                f"controller data (timestamp {s.timestamp:.3f} s) is {lag * 1e3:.0f} ms late"
                f" (limit {c.stale_timeout * 1e3:.0f} ms): silent, stalled or lagging controller",
            )
        if s.safety_status_bits & SAFETY_BITS_EMERGENCY:
            raise FaultError("emergency_stop", "the robot is emergency stopped")
        if s.safety_status_bits & (1 << SAFETY_BIT_PROTECTIVE):
            raise FaultError(
                "protective_stop",
                "the robot is protective stopped; inspect the cell and unlock it on the pendant",
            )
        if s.runtime_state != RUNTIME_PLAYING:
            raise FaultError(
                "program_not_running",
                f"the ur_rtde control script is not running (runtime state {s.runtime_state})",
            )

    def _supervise(self) -> None:
        period = 1.0 / self.config.supervisor_rate
        next_t = time.monotonic()
        while self._running:
            next_t += period
            time.sleep(max(0.0, next_t - time.monotonic()))
            with self._lock:
                if self._fault is not None or self._receive is None:
                    continue
                try:
                    self._check(self._read())
                    self._control.kickWatchdog()
                except FaultError as fault:
                    self._latch(fault)

    def _latch(self, fault: FaultError) -> None:
        """Records the first fault and halts the arm by the fastest path that cannot hang."""
        if self._fault is not None:
            return
        self._fault = fault
        self.fault_time = time.monotonic()
        if self._on_fault is not None:
            self._on_fault(fault, self.fault_time)
        if fault.kind in LINK_FAULTS:
            dashboard_stop(self.config.ip, timeout=0.2)
        elif fault.kind not in ("protective_stop", "emergency_stop", "program_not_running"):
            self._halt()

    def _halt(self) -> None:
        """servoStop + stopJ while the link is healthy, else (or if they fail, or have not
        returned when the arm should be still) the dashboard ``stop``. ur_rtde's stopJ waits
        for the controller and never times out: when the controller vanished mid-call (seen
        with the fake), it blocked the cell process for good. So the calls run in a thread
        joined for the longest stop (``max_joint_speed / stop_deceleration``) + HALT_MARGIN;
        a late one stays behind, harmless: once a fault is latched no ur_rtde call follows."""
        a = self.config.stop_deceleration
        done: list[bool] = []
        if self._link_healthy():
            worker = threading.Thread(
                target=lambda: done.append(
                    bool(self._control.servoStop(a) and self._control.stopJ(a))
                ),
                name="ur-halt",
                daemon=True,
            )
            worker.start()
            worker.join(timeout=self.config.max_joint_speed / a + HALT_MARGIN)
        if done != [True]:
            dashboard_stop(self.config.ip, timeout=0.2)

    # --- the station's calls ---------------------------------------------------------------
    @property
    def fault(self) -> FaultError | None:
        """The latched fault, or None."""
        return self._fault

    def sample(self) -> RobotSample:
        """The newest reading; raises the latched :class:`FaultError`."""
        with self._lock:
            if self._fault is not None:
                raise self._fault
            if self._sample is None:
                raise RuntimeError("UrDriver.sample() before connect()")
            return self._sample

    def servo_j(self, q: np.ndarray, period: float) -> None:
        """Servos towards joint target ``q`` (rad, ur_rtde order) for ``period`` s.

        The step from the previous target is limited per joint to ``max_joint_speed`` times the
        wall-clock time since the previous call, at most ``period``: after a stall Drake's
        real-time simulator catches up with a burst of commands, which would otherwise move the
        arm faster than ``max_joint_speed``. A non-finite or wrongly sized target is a
        ValueError.
        """
        q = check_joint_target(q)
        with self._lock:
            if self._fault is not None:
                raise self._fault
            if not (self._receive.isConnected() and self._control.isConnected()):
                # seen before the supervisor: never call servoJ (it would reconnect) on it
                self._latch(
                    FaultError("link_lost", f"the RTDE connection to {self.config.ip} is closed")
                )
                raise self._fault
            now = time.monotonic()
            base = self._last_target if self._last_target is not None else self._sample.q
            elapsed = period if self._last_target is None else now - self._last_servo_time
            step = self.config.max_joint_speed * min(period, max(elapsed, 0.0))
            q = base + np.clip(q - base, -step, step)
            self._control.servoJ(
                list(q), 0.0, 0.0, period, self.config.servo_lookahead_time, self.config.servo_gain
            )
            self._last_target, self._last_servo_time = q, now

    def stop(self, kind: str, message: str) -> None:
        """Stops the arm now and latches fault ``kind`` (over-force, cell timeout, user)."""
        with self._lock:
            self._latch(FaultError(kind, message))
