"""A fake UR5e e-Series controller for tests: run as a subprocess on a loopback address.

    python tests/fakes/fake_ur.py --host 127.0.0.7 [--load-cell ascii|modbus]
        [--cell-transport pty|tcp] [--block JSON]

It speaks the protocols the unmodified ``ur_rtde`` 1.6.5 client uses:

- dashboard server on 29999 (line protocol: PolyscopeVersion, get serial number, is in remote
  control, robotmode, safetystatus, programState, running, stop, unlock protective stop, ...);
- the script port 30003: a program ``def name(): ... end`` that arrives replaces the running
  one. ``rtde_control`` programs are emulated by the register protocol of ur_rtde's
  ``rtde_control.script`` (command in input int register 0, ready = 1 / done = 2 in output int
  register 0, arguments in input double registers, async progress in output int register 2),
  other programs run as a no-op that ends at once. Deviation: the real 30003 also streams
  realtime-interface state packets; ur_rtde never reads them, so the fake sends none;
- RTDE on 30004, protocol 2: V, v, O, I, S, P from the client, U both ways, M for text messages.

A kinematic UR5e (tests/fakes/ur5e_kinematics.py) moves at the commanded speeds and
accelerations (moveJ, moveL, servoJ, speedJ, stopJ/stopL, servoStop, speedStop), limited to
pi rad/s per joint. The RTDE input watchdog (``rtde_set_watchdog`` from setWatchdog) stops the
program when input int register 0 is not written for 1/min_frequency seconds.

Control on stdin, one JSON object a line: ``{"cmd": "fault", "kind": K}`` with K in
``drop_link`` (close every socket and refuse connections), ``silent`` (sockets stay open,
nothing is sent or read), ``protective_stop``, ``stale`` (timestamp and data freeze),
``lagging`` (the packets from the injection on are sent at half speed, each one twice, so the
timestamp keeps advancing while the data falls behind by 0.5 s a second), ``emergency_stop``,
``cell_silent``, ``over_force`` (the load cell reads ``force_n`` N more, default 20 N: something
pushes the stylus); an optional ``"delay"`` (s) injects it that much
later (the ``fault`` event is stamped when it happens); ``{"cmd": "clear"}`` ends link faults;
``{"cmd": "state"}`` prints the state; ``{"cmd": "quit"}``.
Events on stdout, one JSON object a line, stamped with ``time.monotonic()`` (system-wide on
Linux, so the test process can compare times): ``ready``, ``connected``, ``disconnected``,
``program_started``, ``program_stopped``, ``command``, ``dashboard``, ``moving``, ``halted``,
``watchdog``, ``fault``, ``state``; ``moving`` and ``halted`` carry ``controller_t`` too, the
controller's own clock (cycles run x 2 ms), which a busy machine that runs the loop late does
not stretch.

Length: ~820 lines because it is one faithful fake of three protocols (dashboard, script port,
RTDE) and the program state they share; the RTDE wire format is :mod:`rtde_wire`.
"""

import argparse
import contextlib
import json
import os
import queue
import re
import socket
import struct
import sys
import threading
import time

import numpy as np
import rtde_wire as wire
import ur5e_kinematics as kin

DT = 0.002  # controller cycle (s), e-Series 500 Hz
JOINT_SPEED_LIMIT = np.pi  # rad/s, UR5e
#: rad/s under which every joint counts as halted (``moving``/``halted`` events): a servoJ
#: target that no new one follows is reached exponentially (time constant: its servo time), and
#: from 1e-4 rad/s at 8 ms the rest of the way is 0.8 urad.
STILL = 1e-4
#: Ball centre in the flange frame (m): the offset bracket of models/stylus.sdf.
STYLUS_BALL = np.array([0.07, 0.0, 0.08, 0.0, 0.0, 0.0])
BALL_RADIUS = 0.0025

RUNTIME_STOPPED, RUNTIME_PLAYING, RUNTIME_PAUSED = 1, 2, 4
ROBOT_MODE_RUNNING = 7
SAFETY_NORMAL, SAFETY_PROTECTIVE, SAFETY_ROBOT_ESTOP = 1, 3, 7
BIT_NORMAL, BIT_PROTECTIVE, BIT_ESTOP = 0, 2, 7
REALTIME_CMDS = {24, 11, 9, 10, 6, 25, 26, 27, 38, 58, 66, 67, 68, 69, 70, 71}
CMD_NAMES = {
    1: "movej", 2: "movej_ik", 3: "movel", 4: "movel_fk", 9: "speedj", 10: "speedl",
    11: "servoj", 15: "speed_stop", 16: "servo_stop", 17: "set_payload", 24: "watchdog",
    29: "set_tcp", 31: "protective_stop", 33: "stopl", 34: "stopj", 35: "set_watchdog",
    40: "get_tcp_offset", 255: "stop_script",
}  # fmt: skip
MOTION_CMDS = {1, 2, 3, 4, 9, 10, 11}

_events: queue.SimpleQueue = queue.SimpleQueue()


def emit(event: str, **fields) -> None:
    """Queues one event line for stdout; never blocks (it is called under the controller's
    lock, and a test process slow to read a full pipe must not stall the 500 Hz loop)."""
    fields = {"event": event, "t": time.monotonic(), **fields}
    _events.put(json.dumps(fields, default=lambda o: np.asarray(o).tolist()) + "\n")


def _write_events() -> None:
    while True:
        sys.stdout.write(_events.get())
        sys.stdout.flush()


class PathMotion:
    """A straight path (joint or Cartesian) run with a trapezoidal speed profile."""

    def __init__(self, length: float, speed: float, accel: float, point) -> None:
        self.length, self.vmax, self.accel = length, speed, accel
        self.s, self.v = 0.0, 0.0
        self.point = point  # s -> q (or None if unreachable)
        self.stop_decel: float | None = None

    def step(self, q: np.ndarray) -> tuple[np.ndarray | None, bool]:
        remaining = self.length - self.s
        if self.stop_decel is not None:
            self.v = max(0.0, self.v - self.stop_decel * DT)
        else:
            v_brake = np.sqrt(max(0.0, 2 * self.accel * remaining))
            self.v = min(self.vmax, self.v + self.accel * DT, v_brake)
            if self.v < 1e-9 and remaining > 1e-12:
                self.v = min(self.vmax, self.accel * DT)
        self.s = min(self.length, self.s + self.v * DT)
        q_new = self.point(self.s)
        if q_new is None:
            return None, True
        done = self.s >= self.length - 1e-12 or (self.stop_decel is not None and self.v <= 0)
        return q_new, done


class JointVelocityMotion:
    """speedJ / servoJ / deceleration in joint space; ``target_q`` set for servoJ."""

    def __init__(self, qd: np.ndarray, accel: float, target_q=None, servo_time=0.008):
        self.qd_target, self.accel = np.asarray(qd, float), accel
        self.target_q, self.servo_time = target_q, servo_time
        self.qd = None
        self.decelerating = False

    def step(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        if self.target_q is not None and not self.decelerating:
            qd_new = (self.target_q - q) / max(self.servo_time, DT)
        else:
            dv = self.qd_target - qd
            lim = self.accel * DT
            qd_new = qd + np.clip(dv, -lim, lim)
        qd_new = np.clip(qd_new, -JOINT_SPEED_LIMIT, JOINT_SPEED_LIMIT)
        done = self.decelerating and np.max(np.abs(qd_new)) < 1e-9
        return q + qd_new * DT, qd_new, done


class Controller:
    """The robot, its program (the emulated rtde_control script) and its safety state."""

    def __init__(self, q0: np.ndarray, block: dict | None) -> None:
        self.lock = threading.RLock()
        self.t0 = time.monotonic()
        self.q = np.array(q0, float)
        self.qd = np.zeros(6)
        self.tcp = np.zeros(6)
        self.payload = (0.0, [0.0, 0.0, 0.0])
        self.runtime_state = RUNTIME_STOPPED
        self.program = None  # name of the running program
        self.reg_offset = 0
        self.in_int = [0] * 48
        self.in_double = [0.0] * 48
        self.out_int = [0] * 48
        self.out_double = [0.0] * 48
        self.safety_bits = 1 << BIT_NORMAL
        self.safety_mode = SAFETY_NORMAL
        self.motion = None
        self.blocking = False  # a synchronous command waits for its motion to finish
        self.executing = False
        self.watchdog_hz = 0.0
        self.last_kick = time.monotonic()
        self.async_wr_count = 0
        self.async_op_id = 0
        self.moving = False
        #: Controller cycles run (each DT of the arm's motion, however late the loop ran it).
        self.cycles = 0
        self.stale_snapshot = None
        self.block = block
        self.unlock_requests = 0
        self._pose_key: tuple[bytes, bytes] | None = None
        self._pose: list[float] = []
        self._getters = self._output_getters()

    # --- state for RTDE outputs -------------------------------------------------------------
    def _output_getters(self) -> dict:
        """One function per RTDE output field the fake reports, read when a packet is built."""
        pose = self._tcp_pose
        fields = {
            "timestamp": lambda: time.monotonic() - self.t0,
            "target_q": lambda: list(self.q),
            "actual_q": lambda: list(self.q),
            "target_qd": lambda: list(self.qd),
            "actual_qd": lambda: list(self.qd),
            "actual_TCP_pose": pose,
            "target_TCP_pose": pose,
            "robot_mode": lambda: ROBOT_MODE_RUNNING,
            "joint_mode": lambda: [253] * 6,
            "safety_mode": lambda: self.safety_mode,
            "safety_status": lambda: self.safety_mode,
            "runtime_state": lambda: self.runtime_state,
            # power on, and program running while it plays
            "robot_status_bits": lambda: 1 | (2 if self.runtime_state == RUNTIME_PLAYING else 0),
            "safety_status_bits": lambda: self.safety_bits,
            "speed_scaling": lambda: 1.0,
            "target_speed_fraction": lambda: 1.0,
            "actual_main_voltage": lambda: 48.0,
            "actual_robot_voltage": lambda: 48.0,
            "joint_temperatures": lambda: [30.0] * 6,
            "actual_joint_voltage": lambda: [48.0] * 6,
            "payload": lambda: self.payload[0],
            "payload_cog": lambda: list(self.payload[1]),
        }
        for i in range(len(self.out_int)):
            fields[f"output_int_register_{i}"] = lambda i=i: self.out_int[i]
            fields[f"output_double_register_{i}"] = lambda i=i: self.out_double[i]
        return fields

    def _tcp_pose(self) -> list[float]:
        """The TCP pose (base frame, m and axis-angle rad), computed once per joint state and
        TCP offset: two 500 Hz streams read it between the arm's 2 ms steps."""
        key = (self.q.tobytes(), self.tcp.tobytes())
        if key != self._pose_key:
            self._pose_key, self._pose = key, list(kin.tcp_pose(self.q, self.tcp))
        return self._pose

    def outputs(self, names: list[str] | None = None) -> dict:
        """The output fields ``names`` (a recipe's; None: every field the fake reports) by name,
        as the controller reports them now; a name it does not report is left out."""
        getters = self._getters
        if names is None:
            return {n: get() for n, get in getters.items()}
        return {n: getters[n]() for n in names if n in getters}

    def set_input(self, name: str, value) -> None:
        if name.startswith("input_int_register_"):
            i = int(name.rsplit("_", 1)[1])
            self.in_int[i] = int(value)
            if i == self.reg_offset:
                self.last_kick = time.monotonic()
        elif name.startswith("input_double_register_"):
            self.in_double[int(name.rsplit("_", 1)[1])] = float(value)

    # --- the program --------------------------------------------------------------------------
    def start_program(self, name: str, text: str) -> None:
        with self.lock:
            if self.program is not None:
                self.stop_program("replaced by a new program")
            if self.safety_mode != SAFETY_NORMAL:
                emit("program_refused", reason="robot is not in normal safety mode")
                return
            if name != "rtde_control":
                emit("program_started", name=name)
                emit("program_stopped", name=name, reason="finished")
                return
            # ur_rtde 1.6.5 injects the offset after the comment's newline
            # ("global reg_offset_int = # int register offset\n0    global ..."); the URScript
            # expression continues on the next line, so the value is the first token after it.
            match = re.search(r"global reg_offset_int\s*=\s*(?:#[^\n]*\n)?\s*(\d+)", text)
            if match is None:
                emit("program_refused", reason="no integer register offset in the script")
                return
            self.reg_offset = int(match.group(1))
            self.program = name
            self.runtime_state = RUNTIME_PLAYING
            self.executing = False
            self.blocking = False
            self._async_progress(-1)
            self._oi(0, 1)
            emit("program_started", name=name, reg_offset=self.reg_offset)

    def stop_program(self, reason: str, decel: float = 20.0) -> None:
        with self.lock:
            if self.program is None:
                return
            self.program = None
            self.runtime_state = RUNTIME_STOPPED
            self.watchdog_hz = 0.0
            self.blocking = False
            self._decelerate(decel)
            emit("program_stopped", name="rtde_control", reason=reason)

    def _ii(self, i: int) -> int:
        return self.in_int[self.reg_offset + i]

    def _id(self, i: int) -> float:
        return self.in_double[self.reg_offset + i]

    def _oi(self, i: int, v: int) -> None:
        self.out_int[self.reg_offset + i] = v

    def _async_progress(self, value: int) -> None:
        self.async_wr_count = (self.async_wr_count + 1) % 128
        if value == 0:
            self.async_op_id = (self.async_op_id + 1) % 128
        reg = self.async_wr_count * 65536 + self.async_op_id * 16777216
        if value >= 0:
            reg += min(value, 32767) + 32768
        self._oi(2, reg)

    def script_tick(self) -> None:
        """One cycle of the rtde_control.script main loop (``sync()`` per cycle)."""
        if self.program is None or self.runtime_state != RUNTIME_PLAYING:
            return
        if self.blocking:
            if self.motion is None:
                self.blocking = False
                self._oi(0, 2)
            return
        cmd = self._ii(0)
        if cmd in REALTIME_CMDS:
            self.process(cmd)
            self._oi(0, 1)
        elif cmd == 0:
            self.executing = False
            self._oi(0, 1)
        elif not self.executing:
            self.executing = True
            self.process(cmd)

    def process(self, cmd: int) -> None:
        name = CMD_NAMES.get(cmd, f"cmd_{cmd}")
        if cmd != 24 and not (cmd == 11 and isinstance(self.motion, JointVelocityMotion)):
            emit("command", cmd=cmd, name=name, q=self.q)
        d = [self._id(i) for i in range(18)]
        sync_wait = False
        if cmd in (1, 2, 3, 4):
            target = d[0:6]
            speed, accel, is_async = d[6], d[7], self._ii(1) == 1
            ok = self._start_path(cmd, np.array(target), speed, accel)
            if not ok:
                self.stop_program("inverse kinematics failed")
                return
            if is_async:
                self._async_progress(0)
            else:
                sync_wait = True
        elif cmd == 9:
            self.motion = JointVelocityMotion(np.array(d[0:6]), max(d[6], 1e-3))
        elif cmd == 11:
            target_q = np.array(d[0:6])
            if isinstance(self.motion, JointVelocityMotion) and self.motion.target_q is not None:
                self.motion.target_q, self.motion.servo_time = target_q, d[8]
            else:
                self.motion = JointVelocityMotion(np.zeros(6), 1.0, target_q, d[8])
        elif cmd in (15, 16):
            self._decelerate(max(d[0], 0.1))
        elif cmd == 17:
            self.payload = (d[0], d[1:4])
        elif cmd == 29:
            self.tcp = np.array(d[0:6])
        elif cmd == 31:
            self.protective_stop("triggered by the program")
            return
        elif cmd in (33, 34):
            self._decelerate(max(d[0], 0.1), linear=cmd == 33)
            sync_wait = self._ii(1) != 1 and self.motion is not None
        elif cmd == 35:
            self.watchdog_hz = d[0]
            self.last_kick = time.monotonic()
        elif cmd == 40:
            for i in range(6):
                self.out_double[self.reg_offset + i] = float(self.tcp[i])
        elif cmd == 255:
            self.stop_program("stop script command")
            return
        elif cmd != 24:
            emit("unsupported", cmd=cmd)
        if cmd in REALTIME_CMDS:
            return
        if sync_wait:
            self.blocking = True
        else:
            self._oi(0, 2)

    def _start_path(self, cmd: int, target: np.ndarray, speed: float, accel: float) -> bool:
        q0 = self.q.copy()
        if cmd == 2:
            q_t = kin.inverse_kinematics(target, self.tcp, q0)
            if q_t is None:
                return False
            target, cmd = q_t, 1
        if cmd == 4:
            target, cmd = kin.tcp_pose(target, self.tcp), 3
        if cmd == 1:
            dq = target - q0
            length = float(np.max(np.abs(dq)))
            speed = min(speed, JOINT_SPEED_LIMIT)
            self.motion = PathMotion(
                max(length, 1e-12), speed, accel, lambda s: q0 + dq * (s / max(length, 1e-12))
            )
            return True
        T0 = kin.pose_to_matrix(kin.tcp_pose(q0, self.tcp))
        T1 = kin.pose_to_matrix(target)
        dp = T1[:3, 3] - T0[:3, 3]
        w = kin.matrix_to_rotvec(T1[:3, :3] @ T0[:3, :3].T)
        length = max(float(np.linalg.norm(dp)), 1e-12)
        seed = {"q": q0}

        def point(s: float):
            f = s / length
            T = np.eye(4)
            T[:3, :3] = kin.rotvec_to_matrix(w * f) @ T0[:3, :3]
            T[:3, 3] = T0[:3, 3] + dp * f
            q = kin.inverse_kinematics(kin.matrix_to_pose(T), self.tcp, seed["q"])
            if q is not None:
                seed["q"] = q
            return q

        if kin.inverse_kinematics(target, self.tcp, q0) is None:
            return False
        self.motion = PathMotion(length, speed, accel, point)
        return True

    def _decelerate(self, decel: float, linear: bool = False) -> None:
        if isinstance(self.motion, PathMotion):
            self.motion.stop_decel = decel
        elif self.motion is not None or np.any(self.qd != 0):
            scale = 1.0
            if linear:
                v_tcp = np.linalg.norm(self._tcp_velocity())
                scale = float(np.linalg.norm(self.qd) / v_tcp) if v_tcp > 1e-9 else 1.0
            m = JointVelocityMotion(np.zeros(6), decel * scale)
            m.decelerating = True
            self.motion = m

    def _tcp_velocity(self) -> np.ndarray:
        p0 = kin.tcp_pose(self.q, self.tcp)[:3]
        p1 = kin.tcp_pose(self.q + self.qd * 1e-4, self.tcp)[:3]
        return (p1 - p0) / 1e-4

    def protective_stop(self, reason: str) -> None:
        with self.lock:
            self.safety_bits = 1 << BIT_PROTECTIVE
            self.safety_mode = SAFETY_PROTECTIVE
            self.motion, self.qd = None, np.zeros(6)
            if self.program is not None:
                self.runtime_state = RUNTIME_PAUSED
            self.blocking = False
            emit("protective_stop", reason=reason)

    def emergency_stop(self) -> None:
        with self.lock:
            self.safety_bits = 1 << BIT_ESTOP
            self.safety_mode = SAFETY_ROBOT_ESTOP
            self.motion, self.qd = None, np.zeros(6)
            self.program, self.runtime_state = None, RUNTIME_STOPPED
            emit("emergency_stop")

    # --- the 500 Hz cycle --------------------------------------------------------------------
    def tick(self) -> None:
        with self.lock:
            now = time.monotonic()
            if (
                self.watchdog_hz > 0
                and self.program is not None
                and now - self.last_kick > 1.0 / self.watchdog_hz
            ):
                emit("watchdog", gap=now - self.last_kick, min_frequency=self.watchdog_hz)
                self.stop_program("RTDE input watchdog")
            self.script_tick()
            self._step_motion()
            self.cycles += 1
            moving = bool(np.max(np.abs(self.qd)) > STILL)
            if moving != self.moving:
                self.moving = moving
                event = "moving" if moving else "halted"
                emit(event, q=self.q, force=self.force_n(), controller_t=self.cycles * DT)

    def _step_motion(self) -> None:
        m = self.motion
        if m is None:
            self.qd = np.zeros(6)
            return
        if isinstance(m, PathMotion):
            q_new, done = m.step(self.q)
            if q_new is None:
                self.motion = None
                self.stop_program("inverse kinematics failed")
                return
        else:
            q_new, _, done = m.step(self.q, self.qd)
        self.qd = (q_new - self.q) / DT
        self.q = q_new
        if done:
            self.motion = None
            self.qd = np.zeros(6)
            if isinstance(m, PathMotion) and m.stop_decel is None and self.program is not None:
                self._async_progress(-1)

    # --- the virtual block and the stylus ----------------------------------------------------
    def force_n(self) -> float:
        """Compressive force (N) along the stylus axis from the ball against the block."""
        if not self.block:
            return 0.0
        X = kin.flange_transform(self.q) @ kin.pose_to_matrix(STYLUS_BALL)
        c = X[:3, 3]
        lo = np.array(self.block["center"]) - np.array(self.block["half"])
        hi = np.array(self.block["center"]) + np.array(self.block["half"])
        inside = np.all((c > lo) & (c < hi))
        closest = np.clip(c, lo, hi)
        if inside:
            gaps = np.concatenate([c - lo, hi - c])
            k = int(np.argmin(gaps))
            normal = np.zeros(3)
            normal[k % 3] = -1.0 if k < 3 else 1.0
            depth = BALL_RADIUS + gaps[k]
        else:
            delta = c - closest
            dist = float(np.linalg.norm(delta))
            if dist >= BALL_RADIUS:
                return 0.0
            normal, depth = delta / dist, BALL_RADIUS - dist
        f_ball = self.block["stiffness_n_per_mm"] * depth * 1000.0 * normal
        return float(-f_ball @ X[:3, 2])


class Server:
    """The three TCP servers of one fake controller and their fault switches."""

    def __init__(self, host: str, ctrl: Controller) -> None:
        self.host, self.ctrl = host, ctrl
        self.silent = False
        self.stale = False
        self.lagging = False
        self.link_down = False
        self.sockets: list[socket.socket] = []
        self.listeners: list[socket.socket] = []
        self.sock_lock = threading.Lock()

    def listen(self) -> None:
        for port, handler in ((29999, self._dashboard), (30003, self._script), (30004, self._rtde)):
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind((self.host, port))
            s.listen(8)
            self.listeners.append(s)
            threading.Thread(target=self._accept, args=(s, port, handler), daemon=True).start()

    def _accept(self, listener: socket.socket, port: int, handler) -> None:
        while True:
            try:
                conn, _ = listener.accept()
            except OSError:
                return
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            with self.sock_lock:
                self.sockets.append(conn)
            emit("connected", port=port)
            threading.Thread(target=self._guard, args=(handler, conn, port), daemon=True).start()

    def _guard(self, handler, conn: socket.socket, port: int) -> None:
        try:
            handler(conn)
        except (OSError, ConnectionError, struct.error):
            pass
        finally:
            conn.close()
            emit("disconnected", port=port)

    def drop_link(self) -> None:
        self.link_down = True
        for s in self.listeners:
            # close() alone leaves a listener that a thread is blocked in accept() on listening
            # (the call holds the socket): ur_rtde reconnected within 3 ms of a "drop".
            with contextlib.suppress(OSError):
                s.shutdown(socket.SHUT_RDWR)
            s.close()
        self.listeners = []
        with self.sock_lock:
            for s in self.sockets:
                with contextlib.suppress(OSError):
                    s.shutdown(socket.SHUT_RDWR)
                s.close()
            self.sockets = []

    def clear(self) -> None:
        self.silent = self.stale = self.lagging = False
        if self.link_down:
            self.link_down = False
            self.listen()

    def _wait_while_silent(self) -> None:
        while self.silent:
            time.sleep(0.005)

    @staticmethod
    def _recv_exact(conn: socket.socket, n: int) -> bytes:
        data = b""
        while len(data) < n:
            chunk = conn.recv(n - len(data))
            if not chunk:
                raise ConnectionError("peer closed")
            data += chunk
        return data

    # --- dashboard -----------------------------------------------------------------------------
    def _dashboard(self, conn: socket.socket) -> None:
        conn.sendall(b"Connected: Universal Robots Dashboard Server\n")
        buf = b""
        while True:
            chunk = conn.recv(1024)
            if not chunk:
                return
            self._wait_while_silent()
            buf += chunk
            while b"\n" in buf:
                line, buf = buf.split(b"\n", 1)
                cmd = line.decode(errors="replace").strip()
                emit("dashboard", command=cmd)
                conn.sendall((self._dashboard_reply(cmd) + "\n").encode())

    def _dashboard_reply(self, cmd: str) -> str:
        c = self.ctrl
        if cmd == "PolyscopeVersion":
            return "URSoftware 5.15.0.1234 (Mar 10 2023)"
        if cmd == "get serial number":
            return "20235500001"
        if cmd == "get robot model":
            return "UR5"
        if cmd == "is in remote control":
            return "true"
        if cmd == "robotmode":
            return "Robotmode: RUNNING"
        if cmd in ("safetystatus", "safetymode"):
            names = {1: "NORMAL", 3: "PROTECTIVE_STOP", 7: "ROBOT_EMERGENCY_STOP"}
            return f"{cmd.capitalize()}: {names[c.safety_mode]}"
        if cmd == "programState":
            state = "PLAYING" if c.runtime_state == RUNTIME_PLAYING else "STOPPED"
            return f"{state} {c.program or '<unnamed>'}"
        if cmd == "running":
            return f"Program running: {str(c.runtime_state == RUNTIME_PLAYING).lower()}"
        if cmd == "stop":
            c.stop_program("dashboard stop")
            return "Stopped"
        if cmd == "unlock protective stop":
            c.unlock_requests += 1
            return "Cannot unlock protective stop until 5s after occurrence."
        if cmd == "close safety popup":
            return "closing safety popup"
        if cmd == "quit":
            return "Disconnected"
        return f"could not understand: '{cmd}'"

    # --- script port ------------------------------------------------------------------------
    def _script(self, conn: socket.socket) -> None:
        buf = ""
        while True:
            chunk = conn.recv(65536)
            if not chunk:
                return
            self._wait_while_silent()
            buf += chunk.decode(errors="replace")
            while True:
                lines = buf.split("\n")
                start = next((i for i, ln in enumerate(lines) if ln.startswith("def ")), None)
                if start is None:
                    buf = buf[-4096:]
                    break
                end = next((i for i in range(start + 1, len(lines)) if lines[i] == "end"), None)
                if end is None:
                    break
                name = lines[start][4:].split("(")[0].strip()
                self.ctrl.start_program(name, "\n".join(lines[start : end + 1]))
                buf = "\n".join(lines[end + 1 :])

    # --- RTDE ------------------------------------------------------------------------------------
    def _rtde(self, conn: socket.socket) -> None:
        send_lock = threading.Lock()
        out = {"names": None, "types": None, "struct": None, "period": 0.002, "started": False}
        closed = threading.Event()
        inputs: dict[int, tuple[list[str], list[str], struct.Struct]] = {}

        def send(pkg: bytes) -> None:
            with send_lock:
                conn.sendall(pkg)

        def stream() -> None:
            # Ends with the connection: a client that paused (P) before closing is never sent to
            # again, so a send error alone would leave this loop running for the fake's life.
            next_t = time.monotonic()
            backlog: list[dict] = []  # packets since a lagging fault, sent at half speed
            sent = 0
            while not closed.is_set():
                next_t += out["period"]
                time.sleep(max(0.0, next_t - time.monotonic()))
                if not out["started"] or self.silent:
                    continue
                if self.stale:
                    with self.ctrl.lock:
                        if self.ctrl.stale_snapshot is None:
                            self.ctrl.stale_snapshot = self.ctrl.outputs()
                    values = self.ctrl.stale_snapshot
                else:
                    with self.ctrl.lock:
                        values = self.ctrl.outputs(out["names"])
                    self.ctrl.stale_snapshot = None
                if self.lagging:
                    backlog.append(values)
                    values = backlog[sent // 2]
                    sent += 1
                else:
                    backlog, sent = [], 0
                pairs = zip(out["names"], out["types"], strict=True)
                row = [values.get(n, wire.zero(t)) for n, t in pairs]
                body = out["struct"].pack(*wire.flatten(row))
                try:
                    send(wire.package("U", b"\x01" + body))
                except OSError:
                    return

        threading.Thread(target=stream, daemon=True).start()
        try:
            self._serve_rtde(conn, out, inputs, send)
        finally:
            closed.set()

    def _serve_rtde(self, conn, out: dict, inputs: dict, send) -> None:
        while True:
            size, kind = wire.HEADER.unpack(self._recv_exact(conn, 3))
            body = self._recv_exact(conn, size - 3)
            self._wait_while_silent()
            k = chr(kind)
            if k == "V":
                (version,) = struct.unpack(">H", body)
                send(wire.package("V", bytes([1 if version in (1, 2) else 0])))
            elif k == "v":
                send(wire.package("v", struct.pack(">IIII", 5, 15, 0, 1234)))
            elif k == "O":
                (freq,) = struct.unpack(">d", body[:8])
                names = [n for n in body[8:].decode().split(",") if n]
                types = [wire.OUTPUT_TYPES.get(n, "NOT_FOUND") for n in names]
                emit("rtde_outputs", names=names, frequency=freq)
                if "NOT_FOUND" in types:
                    send(wire.package("O", b"\x00" + ",".join(types).encode()))
                    continue
                out.update(
                    names=names,
                    types=types,
                    struct=wire.recipe_struct(types),
                    period=1.0 / min(max(freq, 1.0), 500.0),
                )
                send(wire.package("O", b"\x01" + ",".join(types).encode()))
            elif k == "I":
                names = [n for n in body.decode().split(",") if n]
                types = [wire.INPUT_TYPES.get(n, "NOT_FOUND") for n in names]
                if "NOT_FOUND" in types:
                    send(wire.package("I", b"\x00" + ",".join(types).encode()))
                    continue
                rid = len(inputs) + 1
                inputs[rid] = (names, types, wire.recipe_struct(types))
                send(wire.package("I", bytes([rid]) + ",".join(types).encode()))
            elif k == "S":
                out["started"] = out["struct"] is not None
                send(wire.package("S", bytes([1 if out["started"] else 0])))
            elif k == "P":
                out["started"] = False
                send(wire.package("P", b"\x01"))
            elif k == "U":
                rid = body[0]
                if rid not in inputs:
                    send(wire.text_message(f"unknown input recipe {rid}", level=2))
                    continue
                names, types, st = inputs[rid]
                values = wire.unflatten(types, st.unpack(body[1 : 1 + st.size]))
                with self.ctrl.lock:
                    for n, v in zip(names, values, strict=True):
                        self.ctrl.set_input(n, v)


def _realtime(priority: int) -> str:
    """Runs this process's threads (all created after this call) under SCHED_FIFO at
    ``priority``: the fake stands for a controller and a transmitter with their own CPUs, so
    the test's load (the session's BLAS threads, other jobs on two cores) must not stall it.
    Returns "" or why it could not."""
    if priority <= 0:
        return "disabled"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as e:
        return str(e)
    return ""


def _inject(ctrl, server, cell, kind: str, msg: dict) -> None:
    emit("fault", kind=kind, q=ctrl.q)
    if kind == "drop_link":
        server.drop_link()
    elif kind == "silent":
        server.silent = True
    elif kind == "stale":
        server.stale = True
    elif kind == "lagging":
        server.lagging = True
    elif kind == "protective_stop":
        ctrl.protective_stop("injected")
    elif kind == "emergency_stop":
        ctrl.emergency_stop()
    elif kind == "cell_silent" and cell:
        cell.silent = True
    elif kind == "over_force" and cell:
        cell.extra_force_n = float(msg.get("force_n", 20.0))
    else:
        emit("error", message=f"unknown fault {kind!r}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--host", required=True, help="loopback address 127.0.0.x")
    ap.add_argument("--q0", default="[0, -1.9, 1.9, -1.571, -1.571, 0]")
    ap.add_argument("--block", default="", help='JSON {"center", "half", "stiffness_n_per_mm"}')
    ap.add_argument("--load-cell", choices=("ascii", "modbus"), default=None)
    ap.add_argument("--cell-transport", choices=("pty", "tcp"), default="pty")
    ap.add_argument("--cell-newtons-per-raw", type=float, default=0.001)
    ap.add_argument("--cell-sign", type=float, default=-1.0)
    ap.add_argument("--cell-offset", type=float, default=1234.0)
    ap.add_argument("--cell-slave", type=int, default=1)
    ap.add_argument("--cell-register", type=int, default=0)
    ap.add_argument("--cell-noise-n", type=float, default=0.0, help="force noise std (N)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--fifo-priority", type=int, default=0, help="SCHED_FIFO priority, 0: off")
    args = ap.parse_args()
    realtime = _realtime(args.fifo_priority)
    threading.Thread(target=_write_events, daemon=True).start()
    if not args.host.startswith("127."):
        raise SystemExit("the fake controller only binds loopback addresses (127.x.x.x)")
    ctrl = Controller(np.array(json.loads(args.q0)), json.loads(args.block) if args.block else None)
    server = Server(args.host, ctrl)
    server.listen()
    cell = None
    if args.load_cell:
        sys.path.insert(0, __file__.rsplit("/", 1)[0])
        from fake_load_cell import FakeLoadCell

        cell = FakeLoadCell(
            args.load_cell,
            ctrl.force_n,
            newtons_per_raw=args.cell_newtons_per_raw,
            sign=args.cell_sign,
            offset=args.cell_offset,
            slave=args.cell_slave,
            register=args.cell_register,
            noise_n=args.cell_noise_n,
            seed=args.seed,
            tcp_host=args.host if args.cell_transport == "tcp" else None,
        )

    def robot_loop() -> None:
        next_t = time.monotonic()
        while True:
            next_t += DT
            time.sleep(max(0.0, next_t - time.monotonic()))
            ctrl.tick()

    threading.Thread(target=robot_loop, daemon=True).start()
    emit("ready", host=args.host, cell_port=cell.port if cell else None, realtime=realtime)
    for line in sys.stdin:
        msg = json.loads(line)
        cmd = msg.get("cmd")
        if cmd == "quit":
            break
        if cmd == "state":
            with ctrl.lock:
                emit(
                    "state",
                    q=ctrl.q,
                    qd=ctrl.qd,
                    runtime_state=ctrl.runtime_state,
                    safety_mode=ctrl.safety_mode,
                    tcp=ctrl.tcp,
                    payload=ctrl.payload,
                    watchdog_hz=ctrl.watchdog_hz,
                    unlock_requests=ctrl.unlock_requests,
                    force=ctrl.force_n(),
                    cell_answers=cell.answers if cell else 0,
                )
        elif cmd == "clear":
            server.clear()
            if cell:
                cell.silent = False
            emit("cleared")
        elif cmd == "fault":
            injection = (ctrl, server, cell, msg["kind"], msg)
            if msg.get("delay"):
                threading.Timer(float(msg["delay"]), _inject, injection).start()
            else:
                _inject(*injection)


if __name__ == "__main__":
    main()
