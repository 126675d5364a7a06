"""One CLI convention: --version, the global options and exit codes in --help, clean usage
lines, the config as the last positional argument, one spelling of the cases, and a
--help that imports no numerics."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
import typer

from hystctl import __version__
from hystctl.cli import commands, main
from hystctl.cli.app import app, case_name, design_of_case

#: Commands that read no YAML config (info: nothing; report: a results folder).
NO_CONFIG = {"info", "report"}

#: What --help must not import: the numerics, HDF5, plotting (each costs 0.1-1 s).
HEAVY = ("numpy", "scipy", "control", "h5py", "matplotlib", "numba", "yaml")

#: A roman case numeral not spelled case-<numeral>.
BARE_CASE = re.compile(r"(?<![\w-])(?:i|ii|iii)(?![\w-])")


def _commands() -> list[tuple[str, object]]:
    """(path, click command) of every visible command, the subcommands of groups too."""
    commands.load([])
    found = []

    def walk(prefix: str, group: object) -> None:
        for name, cmd in sorted(getattr(group, "commands", {}).items()):
            if cmd.hidden:
                continue
            found.append((f"{prefix} {name}".strip(), cmd))
            walk(f"{prefix} {name}", cmd)

    walk("", typer.main.get_command(app))
    return found


def _help(capsys: pytest.CaptureFixture[str], path: str) -> str:
    assert main([*path.split(), "--help"]) == 0
    return capsys.readouterr().out


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"hystctl {__version__}"


def test_top_level_help_states_the_global_options_and_exit_codes(
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    from hystctl.cli.batch import EXIT_FAILED_RUNS
    from hystctl.cli.simulate import EXIT_UNSTABLE

    monkeypatch.setenv("COLUMNS", "2000")  # one line per paragraph
    text = " ".join(_help(capsys, "").split())
    for option in ("--debug", "--threads N", "--version", "--json"):
        assert option in text, option
    assert "Exit codes: 0 success; 2 bad input" in text
    assert f"{EXIT_UNSTABLE} simulate: the closed loop went unstable" in text
    assert f"{EXIT_FAILED_RUNS} sweep: some runs failed" in text
    assert "128+N stopped by signal N" in text
    # and every command's help says where to find them
    assert "--threads N" in _help(capsys, "simulate")


def test_help_imports_no_numerics() -> None:
    """Every --help (and --version) answers without numpy, scipy, control, h5py,
    matplotlib, numba or yaml: that is what makes it answer in a fraction of a second."""
    names = [p for p, _ in _commands()]
    code = (
        "import contextlib, io, json, sys\n"
        "from hystctl.cli import main\n"
        f"runs = [[]] + [[*p.split()] for p in {names!r}]\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    codes = [main([*r, '--help']) for r in runs] + [main(['--version'])]\n"
        f"print(json.dumps([codes, [m for m in {HEAVY!r} if m in sys.modules]]))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    codes, heavy = json.loads(proc.stdout)
    assert set(codes) == {0}
    assert heavy == [], f"--help imported {heavy}"


def test_every_command_follows_the_convention(capsys: pytest.CaptureFixture[str],
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("COLUMNS", "2000")  # the usage line unwrapped
    found = _commands()
    assert {"simulate", "synth", "diagnose", "sweep", "study"} <= {p for p, _ in found}
    for path, cmd in found:
        text = _help(capsys, path)
        usage = next(line for line in text.splitlines() if "Usage:" in line).strip()
        assert "[[" not in usage and "{" not in usage, usage
        arguments = [p for p in cmd.params if p.param_type_name == "argument"]
        options = [p for p in cmd.params if p.param_type_name == "option" and not p.hidden]
        # the config: the last positional argument, never an option
        assert not any("--config" in o.opts for o in options), path
        assert "--config" not in text, path
        if path not in NO_CONFIG:
            assert usage.endswith("[CONFIG]"), usage
            assert "CONFIG" in (arguments[-1].metavar or ""), path
        # the cases: case-i, case-ii, case-iii
        for param in cmd.params:
            if param.name != "case":
                continue
            assert param.default in (None, "case-ii"), (path, param.default)
            assert "case-ii" in param.help and not BARE_CASE.search(param.help), param.help
        assert not re.search(r"--case\s+(?:i|ii|iii)\b", text), path


@pytest.mark.parametrize(("value", "expected", "note"), [
    ("case-ii", "case-ii", False), ("ii", "case-ii", True), ("iii", "case-iii", True),
    ("i", "case-i", True), ("case-iv", "case-iv", False)])
def test_case_names(value: str, expected: str, note: bool,
                    capsys: pytest.CaptureFixture[str]) -> None:
    assert case_name(value, "--case") == expected
    err = capsys.readouterr().err
    assert err == (f"hystctl: note: --case {value} is deprecated; write --case {expected}\n"
                   if note else "")


def test_synth_designs() -> None:
    from hystctl.errors import ConfigError

    assert design_of_case("case-ii") == "ii" and design_of_case("case-iii") == "iii"
    for bad in ("case-i", "iv", "2"):
        with pytest.raises(ConfigError, match="use case-ii or case-iii"):
            design_of_case(bad)


def _two_lines(capsys: pytest.CaptureFixture[str], argv: list[str]) -> tuple[str, str]:
    """Run a command that fails at its output check: (the note, the error line)."""
    assert main(argv) == 2
    note, error = capsys.readouterr().err.splitlines()
    return note, error


def test_the_old_spellings_still_work_with_a_note(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "file").write_text("x")
    bad_out = str(tmp_path / "file" / "out.h5")  # refused before any work
    note, error = _two_lines(capsys, ["synth", "--h2", "--case", "iii", "--out", bad_out])
    assert note == "hystctl: note: --case iii is deprecated; write --case case-iii"
    assert "is a file, not a folder" in error
    note, _ = _two_lines(capsys, ["simulate", "ii", "--out", bad_out])
    assert note == "hystctl: note: simulate ii is deprecated; write simulate case-ii"
    cfg = tmp_path / "d.yaml"
    cfg.write_text("diagnose:\n  quadrature_points: 16\n")
    for argv in (["diagnose", str(tmp_path), "--config", str(cfg), "--out", bad_out],
                 ["diagnose-synth", bad_out, "--config", str(cfg)],
                 ["diagnose-sweep", "--config", str(cfg), "--out", bad_out]):
        note, error = _two_lines(capsys, argv)
        assert note.startswith(f"hystctl: note: --config {cfg} is deprecated; write the "
                               "config as the last argument: hystctl "), note
        assert error.startswith("hystctl: error: "), error


def test_diagnose_takes_the_config_last(tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    from hystctl.cli.diagnose import data_and_config

    cfg = tmp_path / "d.yaml"
    assert data_and_config(["a/", "b.csv", str(cfg)], None) == (["a/", "b.csv"], cfg)
    assert data_and_config(["a/"], None) == (["a/"], None)
    assert capsys.readouterr().err == ""
    for argv, fragment in ((["diagnose", str(cfg)], "no data"),
                           (["diagnose", "a/", "x.yaml", "y.yml"], "takes one CONFIG"),
                           (["diagnose", "a/", str(cfg), "--config", str(cfg)],
                            "two configs")):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and fragment in err, err
