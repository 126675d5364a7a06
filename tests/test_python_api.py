"""docs/python.md: the notebook walk-through of case ii gives ``hystctl simulate case-ii``'s
peak.

The real case ii both ways, with the shipped configs/synth.yaml and configs/simulate.yaml
and every check: the page's first Python block run as it stands (about 4 s), and the
README's quick start, ``hystctl synth --h2`` then ``hystctl simulate case-ii`` reading
the controller file (about 6 s).  Then the controller ``simulate`` synthesizes itself when
no file is there is the same as the notebook's, matrix for matrix.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

import hystctl
from hystctl.cli import main
from hystctl.cli.app import synthesize_controller

REPO = Path(__file__).resolve().parents[1]
PAGE = REPO / "docs" / "python.md"


def walk_through() -> str:
    """The page's first ``python`` block: the case ii walk-through."""
    return re.findall(r"```python\n(.*?)```", PAGE.read_text(), re.S)[0]


def same_matrices(a: hystctl.Controller, b: hystctl.Controller) -> None:
    for name in "ABCD":
        np.testing.assert_array_equal(getattr(a.system, name), getattr(b.system, name))


def test_the_page_says_what_it_runs() -> None:
    block = walk_through()
    assert 20 <= len(block.splitlines()) <= 26
    for call in ("load_config(hystctl.SynthConfig, \"configs/synth.yaml\")",
                 "load_config(hystctl.SimulateConfig, \"configs/simulate.yaml\")",
                 "run_synth(synth_config, \"h2\", \"ii\")",
                 "run_checked_simulation(sim_config, \"case-ii\", controller)"):
        assert call in block
    assert "[hystctl from Python](docs/python.md)" in (REPO / "README.md").read_text()


def test_the_walk_through_gives_the_commands_peak(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(REPO)  # the page runs in the repository root
    notebook: dict = {}
    exec(compile(walk_through(), str(PAGE), "exec"), notebook)
    peak = notebook["result"].metrics.max_error_um
    assert f"case ii peak milling error {peak:.3f} um" in capsys.readouterr().out

    synth = tmp_path / "synth-h2-ii.h5"
    assert main(["synth", "--h2", "configs/synth.yaml", "--case", "case-ii",
                 "--out", str(synth)]) == 0
    capsys.readouterr()
    out = tmp_path / "sim-case-ii-h2.h5"
    assert main(["simulate", "case-ii", "configs/simulate.yaml", "--controller", "h2",
                 "--controllers", str(tmp_path), "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["controller_source"] == str(synth)
    assert abs(summary["max_error_um"] - peak) <= 1e-12
    assert abs(hystctl.read_closed_loop_result(out).metrics.max_error_um - peak) <= 1e-12
    assert summary["converged"] is notebook["result"].convergence.converged

    controller = notebook["controller"]
    same_matrices(hystctl.read_controller(synth), controller)
    # without a controller file, simulate synthesizes it in-process: the same call
    made, _ = synthesize_controller(REPO / "configs" / "synth.yaml", "h2", "ii")
    same_matrices(made, controller)
