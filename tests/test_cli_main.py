"""The CLI entry point: error lines, exit codes and --debug."""

from __future__ import annotations

import json

import pytest

from hystctl import __version__
from hystctl.cli import main
from hystctl.cli.app import app
from hystctl.errors import ConfigError


def test_info_json_is_one_object(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["version"] == __version__
    assert "terfenol-d" in summary["parameter_sets"]


def test_unknown_command_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["no-such-command"]) == 2


@app.command("_raise-config-error", hidden=True)
def _raise_config_error() -> None:
    raise ConfigError("cfg.yaml: unknown key 'modle'; valid keys are: model")


def test_hystctl_error_is_one_line_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["_raise-config-error"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith("hystctl: error: cfg.yaml: unknown key 'modle'")
    assert "Traceback" not in err


def test_debug_shows_traceback(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["_raise-config-error", "--debug"]) == 2
    assert "Traceback" in capsys.readouterr().err
