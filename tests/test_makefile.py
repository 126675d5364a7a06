"""``make all`` runs the paper's results, the quick studies and the report, and nothing
that takes hours; ``make studies`` runs the rest.  Read from ``make -n`` (the commands
make would run, none run), with the results folder in tmp_path.

The durations behind the split are measured in docs/make.md: the weight search, the
diagnosis sweep, the repetitive studies and the slow tests took hours on 2 cores
(issue 27: 3082 s of targets and 68 min of slow tests), the rest of make all minutes.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

#: What make all must run (a command line fragment each).
IN_ALL = ("hystctl fit configs/fit.yaml", "hystctl invert configs/invert.yaml",
          "hystctl synth", "hystctl simulate", "study milling-50hz", "study $s",
          "hystctl diagnose-synth", "hystctl report")

#: What takes hours and is make studies' alone.
LONG = ("study robust", "diagnose-sweep", "-m slow", "synth-repetitive", "study-repetitive",
        "configs/diagnose-e2e.yaml", "synth-2dof-50hz", "s in stroke scale-factor",
        "data/measured/mnzn-ferrite configs/diagnose.yaml")


def _dry_run(target: str, tmp_path: Path) -> str:
    if shutil.which("make") is None:
        pytest.skip("make is not installed")
    proc = subprocess.run(["make", "-n", "--no-print-directory", "-C", str(REPO), target,
                           f"R={tmp_path}"], capture_output=True, text=True, timeout=60,
                          check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout


def test_make_all_runs_the_paper_and_the_quick_studies_only(tmp_path: Path) -> None:
    text = _dry_run("all", tmp_path)
    for fragment in IN_ALL:
        assert fragment in text, fragment
    assert "for s in mismatch delta-h bias;" in text
    for fragment in LONG:
        assert fragment not in text, fragment


def test_make_studies_runs_the_long_ones(tmp_path: Path) -> None:
    text = _dry_run("studies", tmp_path)
    for fragment in LONG:
        assert fragment in text, fragment
    # the controllers and the fit once, then each target without re-synthesizing
    assert text.count("synth --$k configs/synth.yaml --case case-$c --out") == 1


def test_the_stability_pass_has_a_target_of_its_own(tmp_path: Path) -> None:
    # about 2 hours on 2 cores (each of 264 sets diagnosed twice): in neither make all
    # nor make studies
    assert "-m tests.stability_pass --generator all" in _dry_run("stability-pass", tmp_path)
    for target in ("all", "studies"):
        assert "tests.stability_pass" not in _dry_run(target, tmp_path), target
