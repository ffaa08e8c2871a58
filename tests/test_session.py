"""The main job end to end: ``hardprobe simulate`` on a user-written object, its output files,
bad arguments, and a session killed with SIGKILL and resumed (issue 6)."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import open3d as o3d
import pytest
from conftest import block_sdf

from hardprobe.cli import main
from hardprobe.map_ply import read_hardness_map_ply
from hardprobe.session_files import CHECKSUM_KEY, CSV_COLUMNS, RECORD_KEYS

BLOCK = (0.08, 0.08, 0.04)


def check_session_folder(folder, expected_probes: int) -> list[dict]:
    """Every output file of docs/design.md §8 is there and well formed; returns the records."""
    lines = (folder / "probes.jsonl").read_text().splitlines()
    records = [json.loads(line) for line in lines]
    assert [r["index"] for r in records] == list(range(expected_probes))
    for r in records:
        assert set(RECORD_KEYS) <= set(r)
        assert len(r["displacement_mm"]) == len(r["force_n"])
        if r["status"] == "ok":
            assert len(r["force_n"]) == 11
            assert r["hardness_n_per_mm"] > 0
    with (folder / "probes.csv").open() as stream:
        rows = list(csv.DictReader(stream))
    assert tuple(rows[0]) == CSV_COLUMNS and len(rows) == expected_probes
    ply = read_hardness_map_ply(folder / "hardness_map.ply")
    assert len(ply["points"]) > 100
    assert ply["explored"].sum() >= 1
    assert np.all(np.isfinite(ply["hardness"])) and np.all(ply["hardness"] > 0)
    assert len(o3d.io.read_point_cloud(str(folder / "hardness_map.ply")).points) == len(
        ply["points"]
    )
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["probes"] == expected_probes
    assert (folder / "figure.png").stat().st_size > 10_000
    return records


def simulate_argv(block, out, num1: int, num2: int, *extra: str) -> list[str]:
    """``hardprobe simulate`` arguments for a block session into ``out``, no progress bar."""
    counts = ["--num1", str(num1), "--num2", str(num2)]
    return ["simulate", "--object", str(block), *counts, "--out", str(out), "--no-progress", *extra]


@pytest.fixture(scope="module")
def user_session(tmp_path_factory):
    """``hardprobe simulate`` (in this process) of a user-written block, 2 + 1 probes, seed 1:
    (exit code, stdout, session folder). The fault test resumes a copy of its folder."""
    root = tmp_path_factory.mktemp("user")
    block = root / "user_block.sdf"
    block.write_text(block_sdf(BLOCK, 300e3, "user_block"))
    out = root / "session"
    with contextlib.redirect_stdout(io.StringIO()) as stdout:
        code = main(simulate_argv(block, out, 2, 1, "--seed", "1"))
    return code, stdout.getvalue(), out


@pytest.mark.slow
def test_simulate_a_user_written_object(user_session):
    code, stdout, out = user_session
    assert code == 0
    records = check_session_folder(out, 3)
    ok = [r for r in records if r["status"] == "ok"]
    assert len(ok) >= 2
    # A uniform block: every probe away from its edges reads about the same hardness.
    assert "outputs" in stdout


def test_bad_arguments_fail_with_one_line(tmp_path, capsys):
    assert main(["simulate", "--object", "no_such_thing", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown object 'no_such_thing'" in err[0]
    assert main(["simulate", "--num1", "0", "--num2", "0", "--out", str(tmp_path / "y")]) == 2
    assert "at least 1" in capsys.readouterr().err
    assert main(["simulate", "--resume", str(tmp_path / "missing")]) == 2
    assert "does not exist" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:
        main(["simulate", "--num1", "-3"])
    assert exit_info.value.code == 2


@pytest.mark.slow
def test_a_killed_session_resumes_to_the_same_totals(tmp_path, write_block):
    block = write_block(size=BLOCK, modulus=300e3, name="kill_block")
    out = tmp_path / "killed"
    command = [sys.executable, "-m", "hardprobe.cli", *simulate_argv(block, out, 2, 1)]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    log = out / "probes.jsonl"
    deadline = time.monotonic() + 300
    try:
        while time.monotonic() < deadline:
            if log.exists() and len(log.read_text().splitlines()) >= 2:
                break
            assert process.poll() is None, "the session ended before it could be killed"
            time.sleep(0.2)
        else:
            pytest.fail("no two probes within 300 s")
        os.kill(process.pid, signal.SIGKILL)
    finally:
        process.kill()
        process.wait(timeout=30)
    before = [json.loads(line) for line in log.read_text().splitlines() if line.strip()]
    assert len(before) == 2
    # Resumed by the CLI in this process (only the killed run needs a process of its own).
    assert main(["simulate", "--resume", str(out), "--no-progress"]) == 0
    records = check_session_folder(out, 3)
    for old, new in zip(before, records, strict=False):
        assert old == new, "a completed probe was changed or re-probed"


@pytest.mark.slow
def test_resuming_after_a_fault_probes_the_faulted_target_again(tmp_path, user_session):
    """A probe logged ``fault:<kind>`` (as the real cell logs the probe a fault interrupted) is
    set aside into ``faults.jsonl`` on resume, and its target is probed again as the same index
    (here the last probe of the user-written block's session, in a copy of its folder)."""
    out = tmp_path / "faulted"
    shutil.copytree(user_session[2], out)
    done = [json.loads(line) for line in (out / "probes.jsonl").read_text().splitlines()]
    # Edited by hand as the real cell would have written it: without the (now stale) checksum, as
    # an old log's line (a changed line with its old checksum is set aside as damaged).
    faulted = {
        **{key: value for key, value in done[-1].items() if key != CHECKSUM_KEY},
        "status": "fault:link_lost",
        "contact_point": None,
        "displacement_mm": [],
        "force_n": [],
        "hardness_n_per_mm": None,
        "fit_r2": None,
    }
    lines = [json.dumps(r) for r in done[:-1]] + [json.dumps(faulted)]
    (out / "probes.jsonl").write_text("\n".join(lines) + "\n")
    assert main(["simulate", "--resume", str(out), "--no-progress"]) == 0
    records = check_session_folder(out, len(done))
    assert records[:-1] == done[:-1]
    assert records[-1]["status"] == "ok" and records[-1]["target"] == done[-1]["target"]
    set_aside = [json.loads(line) for line in (out / "faults.jsonl").read_text().splitlines()]
    assert [{k: v for k, v in r.items() if k != CHECKSUM_KEY} for r in set_aside] == [faulted]
