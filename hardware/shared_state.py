"""The newest robot sample, force sample and latched fault, shared between two processes.

The cell process writes, the Drake process reads, through ``multiprocessing`` shared memory
(one ``RawArray`` of doubles, one of bytes). Each record is a *seqlock* slot: the writer bumps
a sequence number to odd, copies the values, bumps it to even; a reader copies and retries
until it saw the same even number before and after. So the writer never waits for the reader:
a reader stalled mid-copy (its process holding the GIL elsewhere) cannot delay the cell
process's safety loops. Single writer per slot (the cell process's publisher for the samples;
the driver, under its lock, for the fault). Relies on stores becoming visible in program order
(x86-64 total store order), which holds on the cell PCs this targets.
"""

from __future__ import annotations

import json

import numpy as np

from hardprobe.hardware.faults import FaultError
from hardprobe.hardware.load_cell import ForceSample
from hardprobe.hardware.ur_driver import RobotSample

ROBOT, FORCE, FAULT = 0, 17, 20  # slot starts: [seq, values...]
ROBOT_SIZE, FORCE_SIZE, FAULT_SIZE = 16, 2, 2
NUMBERS = FAULT + 1 + FAULT_SIZE
TEXT_BYTES = 2048
DETAIL_CHARS = 300  # JSON escapes a character in at most 6 bytes: 1800 + the kind fit
READ_TRIES = 1000


class SharedState:
    """The shared records; build with :meth:`allocate` (parent), pass to the child as is."""

    def __init__(self, numbers, text) -> None:
        if len(numbers) != NUMBERS or len(text) != TEXT_BYTES:
            raise ValueError(f"SharedState needs {NUMBERS} doubles and {TEXT_BYTES} bytes")
        self.numbers, self.text = numbers, text

    @classmethod
    def allocate(cls, ctx) -> SharedState:
        """Zeroed shared memory from multiprocessing context ``ctx`` (seq 0: never written)."""
        return cls(ctx.RawArray("d", NUMBERS), ctx.RawArray("c", TEXT_BYTES))

    # --- the seqlock -------------------------------------------------------------------------
    def _write(self, start: int, values: list[float]) -> None:
        a = self.numbers
        a[start] += 1.0
        a[start + 1 : start + 1 + len(values)] = values
        a[start] += 1.0

    def _read(self, start: int, size: int) -> list[float] | None:
        """The slot's values, or None if never written or no consistent copy was seen."""
        a = self.numbers
        for _ in range(READ_TRIES):
            seq = a[start]
            if seq % 2.0:
                continue
            values = a[start + 1 : start + 1 + size]
            if a[start] == seq:
                return values if seq > 0 else None
        return None

    # --- records -----------------------------------------------------------------------------
    def write_sample(self, s: RobotSample) -> None:
        self._write(
            ROBOT,
            [s.host_time, s.timestamp, *s.q, *s.qd, s.safety_status_bits, s.runtime_state],
        )

    def read_sample(self) -> RobotSample | None:
        v = self._read(ROBOT, ROBOT_SIZE)
        if v is None:
            return None
        return RobotSample(
            host_time=v[0],
            timestamp=v[1],
            q=np.array(v[2:8]),
            qd=np.array(v[8:14]),
            safety_status_bits=int(v[14]),
            runtime_state=int(v[15]),
        )

    def write_force(self, s: ForceSample) -> None:
        self._write(FORCE, [s.host_time, s.force_n])

    def read_force(self) -> ForceSample | None:
        v = self._read(FORCE, FORCE_SIZE)
        return None if v is None else ForceSample(v[0], v[1])

    def write_fault(self, fault: FaultError, t: float) -> None:
        """Publishes the latched fault (once: the text first, then its slot)."""
        data = json.dumps([fault.kind[:40], fault.detail[:DETAIL_CHARS]]).encode()
        self.text[: len(data)] = data
        self._write(FAULT, [t, float(len(data))])

    def read_fault(self) -> tuple[FaultError, float] | None:
        """The latched fault and its time (time.monotonic, s), or None."""
        v = self._read(FAULT, FAULT_SIZE)
        if v is None:
            return None
        kind, detail = json.loads(self.text[: int(v[1])].decode())
        return FaultError(kind, detail), v[0]
