"""The files a session writes (docs/design.md §8): ``probes.jsonl``, ``probes.csv``,
``summary.json`` and ``t0.npz`` (``hardness_map.ply`` is :mod:`hardprobe.map_ply`).

``probes.jsonl`` is the session's source of truth: one JSON object per finished probe, appended,
flushed and fsync'ed before the next probe starts, so a killed session loses at most the probe
in progress and resumes from the file. Each line ends with a CRC-32 of itself
(:data:`CHECKSUM_KEY`) and is validated on reading; a line that fails is skipped with a warning
naming it, and set aside in ``probes.rejected.jsonl`` before anything is appended, so one bad
line cannot corrupt the session. Units: metres, seconds, newtons, N/mm.
"""

from __future__ import annotations

import csv
import dataclasses as dc
import json
import math
import os
import re
import warnings
import zipfile
import zlib
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hardprobe.frames import DIRECTION_NAMES
from hardprobe.probing.faults import is_fault
from hardprobe.probing.records import STATUSES, ProbeResult, ProbeTarget

if TYPE_CHECKING:  # hardprobe.perception loads Open3D: only read_t0 needs it
    from hardprobe.perception import ObjectCloud

#: Keys every line of ``probes.jsonl`` has (more may follow, e.g. ``fit`` and ``phase_times``).
RECORD_KEYS: tuple[str, ...] = (
    "index",
    "phase",
    "target",
    "direction",
    "status",
    "contact_point",
    "displacement_mm",
    "force_n",
    "hardness_n_per_mm",
    "fit_r2",
    "t_start",
    "t_end",
)

#: Columns of ``probes.csv``: the record without its curves, points split into x, y, z.
CSV_COLUMNS: tuple[str, ...] = (
    "index",
    "phase",
    "direction",
    "status",
    "target_x",
    "target_y",
    "target_z",
    "contact_x",
    "contact_y",
    "contact_z",
    "hardness_n_per_mm",
    "fit_r2",
    "samples",
    "t_start",
    "t_end",
)


def _finite_or_none(value: float) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def _jsonable(value):
    """numpy scalars/arrays and NaN -> plain JSON (NaN becomes null)."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple | np.ndarray):
        return [_jsonable(v) for v in np.asarray(value, dtype=object).tolist()]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return _finite_or_none(value)
    return value


def result_to_record(result: ProbeResult) -> dict:
    """The JSON object of one probe (keys of :data:`RECORD_KEYS`, then ``result.extra``)."""
    target = result.target
    record = {
        "index": target.index,
        "phase": target.phase,
        "target": target.point.tolist(),
        "direction": target.direction,
        "cloud_index": target.cloud_index,
        "status": result.status,
        "contact_point": None if result.contact_point is None else result.contact_point.tolist(),
        "displacement_mm": result.displacement_mm.tolist(),
        "force_n": result.force_n.tolist(),
        "hardness_n_per_mm": result.hardness_n_per_mm,
        "fit_r2": result.fit_r2,
        "t_start": result.t_start,
        "t_end": result.t_end,
    }
    for key, value in result.extra.items():
        record.setdefault(key, value)
    return _jsonable(record)


def record_to_result(record: dict) -> ProbeResult:
    """Inverse of :func:`result_to_record` (for resuming: replay into the planner)."""
    missing = [key for key in RECORD_KEYS if key not in record]
    if missing:
        raise ValueError(f"probe record {record.get('index')} lacks {', '.join(missing)}")

    def num(key: str) -> float:
        value = record[key]
        return math.nan if value is None else float(value)

    target = ProbeTarget(
        index=int(record["index"]),
        phase=int(record["phase"]),
        point=np.asarray(record["target"], dtype=float),
        direction=record["direction"],
        cloud_index=record.get("cloud_index"),
    )
    extra = {k: v for k, v in record.items() if k not in RECORD_KEYS and k != "cloud_index"}
    return ProbeResult(
        target=target,
        status=record["status"],
        contact_point=None if record["contact_point"] is None else record["contact_point"],
        displacement_mm=np.asarray(record["displacement_mm"], dtype=float),
        force_n=np.asarray(record["force_n"], dtype=float),
        hardness_n_per_mm=num("hardness_n_per_mm"),
        fit_r2=num("fit_r2"),
        t_start=num("t_start"),
        t_end=num("t_end"),
        extra=extra,
    )


#: Key of the checksum that ends every line :class:`ProbeLog` writes: the CRC-32 (8 hex digits)
#: of the line's JSON text without it. Lines without one (logs written before it) are read too.
CHECKSUM_KEY = "crc32"
#: Where :func:`set_aside_bad_records` moves the lines it cannot use, beside ``probes.jsonl``.
REJECTED_NAME = "probes.rejected.jsonl"
_CHECKSUM_TAIL = re.compile(r', "crc32": "([0-9a-f]{8})"\}$')


class ProbeLogWarning(UserWarning):
    """A line of ``probes.jsonl`` that was skipped or set aside (the message names it)."""


def _record_line(record: dict) -> str:
    """One line of ``probes.jsonl`` (no newline): the record's JSON, its checksum last."""
    body = json.dumps(record, allow_nan=False)
    return f'{body[:-1]}, "{CHECKSUM_KEY}": "{zlib.crc32(body.encode()):08x}"}}'


def _reject_constant(name: str):
    raise ValueError(f"{name} is not a JSON number")


def _is_number(value, allow_none: bool = False) -> bool:
    if value is None:
        return allow_none
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _is_count(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _check_point(record: dict, key: str, allow_none: bool = False) -> None:
    value = record[key]
    if value is None and allow_none:
        return
    if not (isinstance(value, list) and len(value) == 3 and all(map(_is_number, value))):
        raise ValueError(f"{key} is not 3 finite numbers: {json.dumps(value)[:60]}")


def _check_record(record: dict) -> None:
    """Raises ValueError naming the first key of ``record`` that a probe record cannot have."""
    missing = [key for key in RECORD_KEYS if key not in record]
    if missing:
        raise ValueError(f"missing keys {', '.join(missing)}")
    if not _is_count(record["index"]):
        raise ValueError(f"index is not a whole number >= 0: {json.dumps(record['index'])[:60]}")
    if record["phase"] not in (1, 2) or isinstance(record["phase"], bool):
        raise ValueError(f"phase is not 1 or 2: {json.dumps(record['phase'])[:60]}")
    _check_point(record, "target")
    _check_point(record, "contact_point", allow_none=True)
    if record["direction"] not in DIRECTION_NAMES:
        raise ValueError(f"direction is not one of {' '.join(DIRECTION_NAMES)}")
    status = record["status"]
    if not (isinstance(status, str) and (status in STATUSES or status.startswith("fault:"))):
        raise ValueError(f"status is not a probe status: {json.dumps(status)[:60]}")
    curves = [record["displacement_mm"], record["force_n"]]
    for key, curve in zip(("displacement_mm", "force_n"), curves, strict=True):
        if not (isinstance(curve, list) and all(_is_number(v, True) for v in curve)):
            raise ValueError(f"{key} is not a list of numbers")
    if len(curves[0]) != len(curves[1]):
        raise ValueError(f"displacement_mm has {len(curves[0])} samples, force_n {len(curves[1])}")
    for key in ("hardness_n_per_mm", "fit_r2", "t_start", "t_end"):
        if not _is_number(record[key], allow_none=True):
            raise ValueError(
                f"{key} is not a finite number or null: {json.dumps(record[key])[:60]}"
            )
    cloud_index = record.get("cloud_index")
    if cloud_index is not None and not _is_count(cloud_index):
        raise ValueError(f"cloud_index is not a whole number >= 0 or null: {cloud_index!r}")


def _parse_line(raw: bytes) -> dict:
    """The probe record of one line of ``probes.jsonl``; ValueError saying why it is unusable."""
    try:
        text = raw.decode("utf-8").rstrip()
    except UnicodeDecodeError:
        raise ValueError("not UTF-8 text") from None
    match = _CHECKSUM_TAIL.search(text)
    body = text if match is None else text[: match.start()] + "}"
    if match is not None and f"{zlib.crc32(body.encode()):08x}" != match.group(1):
        raise ValueError("checksum mismatch: the line was changed or damaged after it was written")
    try:
        record = json.loads(body, parse_constant=_reject_constant)
    except json.JSONDecodeError as e:
        raise ValueError(f"not JSON ({e.msg}, column {e.colno})") from None
    if not isinstance(record, dict):
        raise ValueError(f"not a JSON object but {type(record).__name__}")
    if CHECKSUM_KEY in record:
        raise ValueError(f"{CHECKSUM_KEY} is not the last key or not 8 hex digits")
    _check_record(record)
    return record


def _scan(path: Path) -> tuple[list[tuple[bytes, dict]], list[dict], bool]:
    """(the usable lines with their records, the rejected lines as ``{"line", "reason",
    "text"}``, whether the file needs rewriting: a bad, blank or unterminated line)."""
    if path.is_dir():
        raise IsADirectoryError(f"{path} is a directory, not a probe log")
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist")
    data = path.read_bytes()
    lines = data.split(b"\n")
    dirty = bool(data) and not data.endswith(b"\n")
    if not dirty:
        lines.pop()  # the empty piece after the last newline
    good: list[tuple[bytes, dict]] = []
    bad: list[dict] = []
    seen: dict[int, int] = {}
    for number, raw in enumerate(lines, start=1):
        if not raw.strip():
            dirty = True
            continue
        try:
            record = _parse_line(raw)
            first = seen.setdefault(record["index"], number)
            if first != number:
                raise ValueError(f"repeats probe index {record['index']} of line {first}")
        except ValueError as e:
            reason = str(e)
            if number == len(lines) and not data.endswith(b"\n"):
                reason += " (the last line, cut short: the session was killed while writing)"
            bad.append({"line": number, "reason": reason, "text": raw.decode("utf-8", "replace")})
            continue
        good.append((raw.rstrip(), record))
    return good, bad, dirty or bool(bad)


def _durable_write(path: Path, lines: Iterable[bytes], mode: str = "wb") -> None:
    with path.open(mode) as stream:
        for line in lines:
            stream.write(line + b"\n")
        stream.flush()
        os.fsync(stream.fileno())


def _replace(path: Path, lines: Iterable[bytes]) -> None:
    """Replaces ``path`` by ``lines`` atomically (a temporary file, fsync, rename, fsync of the
    folder), so a kill leaves the old file or the new one, never a mix."""
    temporary = path.with_suffix(path.suffix + ".tmp")
    _durable_write(temporary, lines)
    os.replace(temporary, path)
    folder = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(folder)
    finally:
        os.close(folder)


class ProbeLog:
    """Appends probe records to ``probes.jsonl``, each checksummed and durable before
    :meth:`append` returns. Before its first append it sets aside any bad line already in the
    file (:func:`set_aside_bad_records`), so a record never follows garbage."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._checked = False

    def append(self, result: ProbeResult) -> dict:
        if not self._checked and self.path.exists():
            set_aside_bad_records(self.path)
        self._checked = True
        record = result_to_record(result)
        _durable_write(self.path, [_record_line(record).encode()], mode="ab")
        return record


def read_probe_log(path: str | Path) -> list[dict]:
    """The probe records of ``probes.jsonl``, in file order (the file is not changed).

    Every line is checked: its checksum if it has one, then that it is a JSON object with the
    keys and value types of a probe record and a probe index no earlier line has. A line that
    fails (garbage, a line cut short by a kill, an edited line) is skipped with a
    :class:`ProbeLogWarning` naming ``path:line`` and why; :func:`set_aside_bad_records` moves
    such lines out of the log.
    """
    path = Path(path)
    good, bad, _ = _scan(path)
    for line in bad:
        warnings.warn(
            f"{path}:{line['line']}: {line['reason']}; line skipped", ProbeLogWarning, stacklevel=2
        )
    return [record for _, record in good]


def set_aside_bad_records(path: str | Path) -> list[dict]:
    """Moves every unusable line of ``probes.jsonl`` (see :func:`read_probe_log`) to
    ``probes.rejected.jsonl`` beside it, as ``{"line", "reason", "text"}`` objects, with a
    :class:`ProbeLogWarning` each; returns them. The good lines are kept byte for byte; the log
    is rewritten atomically (after the rejects are durable), and only when something changed,
    so the next append starts on a fresh line after a good record.
    """
    path = Path(path)
    good, bad, dirty = _scan(path)
    if bad:
        rejected = [json.dumps(line).encode() for line in bad]
        _durable_write(path.with_name(REJECTED_NAME), rejected, mode="ab")
        for line in bad:
            warnings.warn(
                f"{path}:{line['line']}: {line['reason']}; set aside in {REJECTED_NAME}",
                ProbeLogWarning,
                stacklevel=2,
            )
    if dirty:
        _replace(path, (raw for raw, _ in good))
    return bad


def set_aside_faults(path: str | Path) -> list[dict]:
    """Moves the fault records (status ``fault:<kind>``) at the end of ``probes.jsonl`` to
    ``faults.jsonl`` beside it, so a resumed session probes those targets again under the same
    indices; returns them. Bad lines are set aside first (:func:`set_aside_bad_records`); the
    rewrite is atomic.

    A fault ends a session, so its record is the last; one before a completed probe is an
    error (the log was edited).
    """
    path = Path(path)
    set_aside_bad_records(path)
    records = read_probe_log(path)
    kept = list(records)
    while kept and is_fault(kept[-1]["status"]):
        kept.pop()
    faults = records[len(kept) :]
    stray = [r["index"] for r in kept if is_fault(r["status"])]
    if stray:
        raise ValueError(f"{path}: fault records of probes {stray} precede completed probes")
    if not faults:
        return []
    _durable_write(
        path.with_name("faults.jsonl"), [_record_line(r).encode() for r in faults], mode="ab"
    )
    _replace(path, [_record_line(r).encode() for r in kept])
    return faults


#: The segmented camera cloud T0 of a session (:func:`write_t0`), beside ``probes.jsonl``.
T0_NAME = "t0.npz"


def write_t0(path: str | Path, cloud: ObjectCloud) -> None:
    """Writes T0 (every field of ``cloud``: points and normals in W, m, and the segmentation's
    counts) durably and atomically, so a resumed simulation plans on the same cloud."""
    path = Path(path)
    temporary = path.with_name(path.name + ".tmp")
    with temporary.open("wb") as stream:
        np.savez(stream, **{f.name: getattr(cloud, f.name) for f in dc.fields(cloud)})
        stream.flush()
        os.fsync(stream.fileno())
    os.replace(temporary, path)


def read_t0(path: str | Path) -> ObjectCloud:
    """The T0 of :func:`write_t0`; ValueError naming the file when it is not one."""
    from hardprobe.perception import ObjectCloud

    path = Path(path)
    names = [f.name for f in dc.fields(ObjectCloud)]
    try:
        with np.load(path, allow_pickle=False) as data:
            missing = [n for n in names if n not in data.files]
            if missing:
                raise ValueError(f"{path}: not a T0 file (lacks {', '.join(missing)})")
            values = {n: data[n] for n in names}
    except (OSError, EOFError, zipfile.BadZipFile) as error:
        raise ValueError(f"{path}: not a T0 file ({error.__class__.__name__})") from None
    points, normals = values["points"], values["normals"]
    if points.ndim != 2 or points.shape[1:] != (3,) or len(points) == 0:
        raise ValueError(f"{path}: points must be a non-empty (n, 3) array, got {points.shape}")
    if normals.shape != points.shape:
        raise ValueError(f"{path}: normals {normals.shape} do not match points {points.shape}")
    if not (np.all(np.isfinite(points)) and np.all(np.isfinite(normals))):
        raise ValueError(f"{path}: points or normals are not all finite")
    counts = {n: int(values[n]) for n in names if n not in ("points", "normals", "table_plane")}
    return ObjectCloud(points, normals, values["table_plane"], **counts)


#: The last line of a text file :func:`seal_text` sealed: its CRC-32 over the text before it.
SEAL_PREFIX = "# crc32: "


def seal_text(text: str) -> str:
    """``text`` (ending in a newline) with a last comment line holding its CRC-32, so an edit
    made after it was written is found (``session.yaml``; YAML readers skip the comment)."""
    return f"{text}{SEAL_PREFIX}{zlib.crc32(text.encode()):08x}\n"


def check_sealed_text(text: str) -> None:
    """Raises ValueError when ``text`` carries a :func:`seal_text` line that does not match
    it; text without one (written before the seal) passes."""
    body, _, last = text.rstrip("\n").rpartition("\n")
    if not last.startswith(SEAL_PREFIX):
        return
    if last[len(SEAL_PREFIX) :].strip() != f"{zlib.crc32((body + chr(10)).encode()):08x}":
        raise ValueError(
            "was changed after the session started (its crc32 line does not match); a changed "
            "spec would relabel the probes already taken: restore it or start a new session"
        )


def write_probes_csv(records: Iterable[dict], path: str | Path) -> None:
    """``probes.csv``: one row per probe with :data:`CSV_COLUMNS` (curves left out)."""
    with Path(path).open("w", newline="", encoding="utf-8") as stream:
        writer = csv.DictWriter(stream, fieldnames=CSV_COLUMNS)
        writer.writeheader()
        for r in records:
            contact = r["contact_point"] or [None, None, None]
            writer.writerow(
                {
                    "index": r["index"],
                    "phase": r["phase"],
                    "direction": r["direction"],
                    "status": r["status"],
                    "target_x": r["target"][0],
                    "target_y": r["target"][1],
                    "target_z": r["target"][2],
                    "contact_x": contact[0],
                    "contact_y": contact[1],
                    "contact_z": contact[2],
                    "hardness_n_per_mm": r["hardness_n_per_mm"],
                    "fit_r2": r["fit_r2"],
                    "samples": len(r["force_n"]),
                    "t_start": r["t_start"],
                    "t_end": r["t_end"],
                }
            )


def write_summary(path: str | Path, summary: dict) -> None:
    """``summary.json``, NaN written as null."""
    Path(path).write_text(json.dumps(_jsonable(summary), indent=2, allow_nan=False) + "\n")
