"""The command line's conventions: --version, -v/-q with logging, the exit codes, one --object
flag, ``hardprobe scenario``, a description for every command."""

from __future__ import annotations

import logging
import re
from importlib.metadata import version
from pathlib import Path

import pytest

from hardprobe.cli import build_parser, exit_codes, main
from hardprobe.cli.templates import template_text

ROOT = Path(__file__).resolve().parents[1]


def test_version_names_hardprobe_and_drake(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    assert f"hardprobe {version('hardprobe')}" in out and f"Drake {version('drake')}" in out


def test_every_command_has_a_description():
    parser = build_parser()
    (sub,) = [a for a in parser._actions if a.dest == "command"]
    for name, command in sub.choices.items():
        assert command.description, f"hardprobe {name} has no description"


def test_the_old_object_name_flag_is_refused_naming_the_new_one(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["run", "--object-name", "steak"])
    assert exit_info.value.code == exit_codes.EXIT_USAGE
    assert "use --object NAME" in capsys.readouterr().err
    args = build_parser().parse_args(["run", "--object", "steak"])
    assert args.object == "steak"


def test_run_without_a_scenario_points_to_the_template_command(capsys, tmp_path):
    code = main(["run", "--object", "pad", "--out", str(tmp_path / "x")])
    assert code == exit_codes.EXIT_USAGE
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "hardprobe scenario --write cell.yaml" in err[0]
    assert not (tmp_path / "x").exists()


def test_scenario_writes_the_packaged_template_and_never_overwrites(tmp_path, capsys):
    path = tmp_path / "cell.yaml"
    assert main(["scenario", "--write", str(path)]) == 0
    assert path.read_text() == (ROOT / "hardware" / "cell.yaml").read_text()
    assert "REQUIRED-BLANK" in path.read_text()
    path.write_text("mine")
    assert main(["scenario", "--write", str(path)]) == exit_codes.EXIT_USAGE
    assert "--force" in capsys.readouterr().err
    assert path.read_text() == "mine"
    assert main(["scenario", "--sim", "--write", str(path), "--force"]) == 0
    assert path.read_text() == template_text("sim")
    assert main(["scenario", "--write", str(tmp_path / "no" / "cell.yaml")]) == 2


def test_quiet_hides_the_info_lines_and_verbose_shows_debug(tmp_path, capsys):
    assert main(["scenario", "--write", str(tmp_path / "a.yaml")]) == 0
    assert "wrote the real cell's template" in capsys.readouterr().err
    assert main(["-q", "scenario", "--write", str(tmp_path / "b.yaml")]) == 0
    assert capsys.readouterr().err == ""
    assert main(["scenario", "-q", "--write", str(tmp_path / "c.yaml")]) == 0
    assert capsys.readouterr().err == ""
    main(["-v", "scenario", "--write", str(tmp_path / "a.yaml")])
    assert logging.getLogger("hardprobe").isEnabledFor(logging.DEBUG)
    err = capsys.readouterr().err
    assert "hardprobe: error: --write" in err and "where it was raised" in err


def _table_codes(text: str) -> dict[int, str]:
    """code -> meaning, from the Markdown table whose header starts ``| exit code |``."""
    table = text[text.index("| exit code |") :].split("\n\n")[0]
    return {
        int(m.group(1)): m.group(2).strip()
        for m in re.finditer(r"^\| `(\d+)` \| ([^|]+)\|", table, flags=re.MULTILINE)
    }


@pytest.mark.parametrize("doc", ["README.md", "docs/design.md"])
def test_the_documented_exit_codes_are_the_implemented_ones(doc):
    codes = _table_codes((ROOT / doc).read_text())
    implemented = {
        exit_codes.EXIT_DONE: "done",
        exit_codes.EXIT_RUNTIME: "runtime error",
        exit_codes.EXIT_USAGE: "usage error",
        exit_codes.EXIT_FAULT: "fault",
        exit_codes.EXIT_INTERRUPTED: "interrupted",
    }
    assert set(codes) == set(implemented), codes
    for code, word in implemented.items():
        assert word in codes[code].lower(), (code, codes[code])


def test_errors_map_to_their_exit_codes():
    assert exit_codes.exit_code_of(ValueError("bad")) == 2
    assert exit_codes.exit_code_of(FileNotFoundError("gone")) == 2
    assert exit_codes.exit_code_of(ConnectionRefusedError("no")) == 1
    assert exit_codes.exit_code_of(RuntimeError("time cap")) == 1
    assert exit_codes.exit_code_of(KeyboardInterrupt()) == 130


def test_a_session_runs_with_one_blas_thread(tmp_path, monkeypatch):
    """A session holds BLAS to one thread (``SESSION_BLAS_THREADS``) whatever the process had
    (here 2), from the CLI as from a benchmark calling ``run_session``: a second OpenBLAS
    thread beside Drake only spun (docs/measurements.md, issue 13 round 6)."""
    from threadpoolctl import threadpool_info, threadpool_limits

    from hardprobe.station import runner

    class StopSessionError(Exception):
        pass

    seen: list[int] = []

    def record_threads(*_):
        seen.extend(i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas")
        raise StopSessionError

    monkeypatch.setattr(runner, "build_session", record_threads)
    argv = ["simulate", "--num1", "1", "--num2", "0", "--no-progress", "--out", str(tmp_path / "s")]
    with threadpool_limits(limits=2, user_api="blas"):
        with pytest.raises(StopSessionError):
            main(argv)
        assert {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"} == {2}
    assert seen and set(seen) == {1}, seen
