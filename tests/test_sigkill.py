"""SIGKILL at the worst moments (issue 9, cases 3 and 7).

A real ``hystctl simulate`` runs in a subprocess; the test polls the output folder and
kills the run with SIGKILL the moment a given output first appears -- each output's
temporary, and each final name.  After every kill, no file under a final name may be
partial (each HDF5 result reads back, each PNG ends with its IEND chunk), and the
temporaries of the previous killed run must be gone: the next run removes them.  A
last, complete run leaves no temporary at all.

Each kill round is one short simulation (0.6 s reference, 16 x 16 relays, no
re-runs): about 3 s with the interpreter start, seven rounds in all.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hystctl.cli import main
from hystctl.io.files import TMP_MARK
from hystctl.io.hdf5 import read_result
from tests.test_cli_simulate import write_config, write_pi

REPO = Path(__file__).resolve().parents[1]
PNG_END = b"IEND\xaeB`\x82"

#: (suffix of the output, True: its temporary, False: its final name)
MOMENTS = [(s, tmp) for s in (".h5", ".png", "-loops.png") for tmp in (True, False)]


def _matches(name: str, stem: str, suffix: str, temporary: bool) -> bool:
    final = f"{stem}{suffix}"
    return name.startswith(f".{final}{TMP_MARK}") if temporary else name == final


def _kill_when(argv: list[str], folder: Path, stem: str, suffix: str,
               temporary: bool) -> int:
    """Start ``hystctl argv``; SIGKILL it when the output first appears; return its pid."""
    code = "import sys; from hystctl.cli import main; sys.exit(main(sys.argv[1:]))"
    proc = subprocess.Popen([sys.executable, "-c", code, *argv], cwd=REPO,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline:
            names = os.listdir(folder) if folder.is_dir() else []
            if any(_matches(n, stem, suffix, temporary) for n in names):
                proc.send_signal(signal.SIGKILL)
                break
            if proc.poll() is not None:
                pytest.fail(f"the run ended before {stem}{suffix} appeared: "
                            f"{proc.stderr.read().decode()}")
            time.sleep(0.0005)
        else:
            pytest.fail(f"{stem}{suffix} never appeared")
    finally:
        proc.kill()
        proc.wait()
        proc.stderr.close()
    return proc.pid


def _assert_no_partial_final_file(folder: Path) -> None:
    for p in folder.iterdir():
        if p.name.startswith("."):
            continue
        if p.suffix == ".h5":
            assert "series" in read_result(p), p
        elif p.suffix == ".png":
            assert p.read_bytes().endswith(PNG_END), p


def _temporaries(folder: Path) -> list[str]:
    return sorted(n for n in os.listdir(folder) if TMP_MARK in n)


def test_sigkill_leaves_no_partial_file_and_the_next_run_cleans_up(tmp_path: Path) -> None:
    ctrl = write_pi(tmp_path / "ctrl.h5")
    cfg = write_config(tmp_path, checks={"halved_step": False, "no_tone": False})
    folder = tmp_path / "out"
    previous_pid = None
    for k, (suffix, temporary) in enumerate(MOMENTS):
        stem = f"sim{k}"
        argv = ["simulate", "case-ii", str(cfg), "--controller-file", str(ctrl),
                "--out", str(folder / f"{stem}.h5")]
        pid = _kill_when(argv, folder, stem, suffix, temporary)
        _assert_no_partial_final_file(folder)
        left = _temporaries(folder)
        if previous_pid is not None:  # this run removed what the killed one before left
            assert not [n for n in left if f"{TMP_MARK}{previous_pid}-" in n], left
        previous_pid = pid
    assert main(["simulate", "case-ii", str(cfg), "--controller-file", str(ctrl),
                 "--out", str(folder / "final.h5")]) == 0
    assert _temporaries(folder) == []
    _assert_no_partial_final_file(folder)
    assert {"final.h5", "final.png", "final-loops.png"} <= set(os.listdir(folder))
