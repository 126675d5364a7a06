"""Hostile conditions while writing outputs: one test (or a parametrized family) per point.

1. every ``OSError`` of a write is one ``OutputPathError`` line, no temporary left;
2. a file-size limit (``ulimit -f``) gives exit 2 and one line, not SIGXFSZ or a crash;
3. a folder that turns read-only mid-run (``os.replace`` fails with EROFS);
4. an ``--out`` name over the file system's name limit;
5. a FIFO where an output goes: refused, and still a FIFO;
6. a SIGKILL at every unlink / rename of simulate's commit never leaves files of two
   runs side by side;
7. two writers to one ``--out`` at once leave one run's set;
8. a compressed-HDF5 bomb given as ``--model`` is refused quickly, in little memory;
9. a result that says a newer hystctl wrote it is refused ("newer");
10. an edited model file (a parameter turned string or array) is one line, exit 2.

Runs of the real command in a fresh interpreter (``CLI``) use the fast simulate setup of
``tests/test_cli_simulate.py`` (0.6 s reference, 16 x 16 relays, the PI controller, no
halved-step / no-tone / settled / ensemble re-runs): about 3 s each with the start.
Run A is the default bias point, run B ``loop.bias_field = 2e4 A/m``: every one of
their three outputs differs byte for byte (checked in the ``refs`` fixture).
"""

from __future__ import annotations

import dataclasses
import errno
import os
import resource
import shutil
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from hystctl.cli import main
from hystctl.errors import OutputPathError
from hystctl.figures.diagnosis import FIGURES
from hystctl.io.files import TMP_MARK, atomic_path
from hystctl.io.hdf5 import read_result, write_result
from hystctl.models.parameters import TERFENOL_D
from tests.test_cli_simulate import write_config, write_pi
from tests.test_hostile_input import no_numerics, one_line_exit_2  # noqa: F401 (fixture)

REPO = Path(__file__).resolve().parents[1]
PNG_END = b"IEND\xaeB`\x82"

#: ``hystctl ARGS`` in a fresh interpreter, as tests/test_sigkill.py runs it.
CLI = "import sys; from hystctl.cli import main; sys.exit(main(sys.argv[1:]))"

#: The same, printing "SECONDS MAXRSS_KIB" of ``main`` itself on stdout (point 8).
MEASURED_CLI = """\
import resource, sys, time
from hystctl.cli import main
t = time.monotonic()
code = main(sys.argv[1:])
t = time.monotonic() - t
print(t, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
sys.exit(code)
"""

#: The same, with each ``os.unlink`` / ``os.replace`` of a path in ``$HW_SLOW_DIR`` held
#: ``PAUSE`` seconds before and after.  The product's calls and their order are
#: unchanged; only the states between them last long enough (60 ms instead of a few
#: microseconds) for the poller of points 6 and 7 to see each one and kill there.
#: With ``$HW_BARRIER`` set, the replace that finishes the HDF5 temporary (before the
#: commit and its lock) waits until two runs have reached it, so that two writers
#: commit at the same moment (point 7); it gives up after 60 s, so it cannot deadlock.
SLOW_CLI = """\
import os, sys, time
from pathlib import Path
FOLDER = os.path.realpath(os.environ["HW_SLOW_DIR"])
BARRIER = os.environ.get("HW_BARRIER")
PAUSE = 0.03
_replace, _unlink = os.replace, os.unlink

def _here(p):
    return os.path.dirname(os.path.realpath(os.fspath(p))) == FOLDER

def _barrier():
    Path(BARRIER, str(os.getpid())).touch()
    end = time.monotonic() + 60
    while len(os.listdir(BARRIER)) < 2 and time.monotonic() < end:
        time.sleep(0.001)

def replace(src, dst, *a, **k):
    if not _here(dst):
        return _replace(src, dst, *a, **k)
    time.sleep(PAUSE)
    try:
        return _replace(src, dst, *a, **k)
    finally:
        time.sleep(PAUSE)

def unlink(p, *a, **k):
    if not _here(p):
        return _unlink(p, *a, **k)
    time.sleep(PAUSE)
    try:
        return _unlink(p, *a, **k)
    finally:
        time.sleep(PAUSE)

import fcntl
_flock = fcntl.flock

def flock(fd, op):  # the commit takes the folder's lock first: meet just before it
    if BARRIER and op == fcntl.LOCK_EX:
        _barrier()
    return _flock(fd, op)

os.replace, os.unlink, fcntl.flock = replace, unlink, flock
from hystctl.cli import main
sys.exit(main(sys.argv[1:]))
"""

#: The re-runs a simulate run can skip: the fast setup of the brief.
FAST_CHECKS = {"halved_step": False, "no_tone": False, "settled": False, "ensemble": "never"}

#: simulate's outputs for ``--out sim.h5``, the anchor (result) first.
OUTPUTS = ("sim.h5", "sim.png", "sim-loops.png")

#: Run B: another bias point, so that its outputs differ from run A's [A/m].
B_BIAS = 2e4


def _run(code: str, argv: list, fsize: int | None = None, timeout: float = 180,
         env: dict | None = None) -> subprocess.CompletedProcess:
    """Run ``code`` with ``argv`` from the repository root; pipes closed on return."""

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))

    return subprocess.run([sys.executable, "-c", code, *map(str, argv)], cwd=REPO,
                          capture_output=True, text=True, timeout=timeout,
                          preexec_fn=limit if fsize else None,
                          env={**os.environ, **(env or {})})


def _files_under(folder: Path) -> list[str]:
    """Every file (hidden ones too) under ``folder``; [] if it does not exist."""
    return sorted(os.path.join(d, n) for d, _, names in os.walk(folder) for n in names)


def _temporaries(folder: Path) -> list[str]:
    return sorted(n for n in os.listdir(folder) if TMP_MARK in n) if folder.is_dir() else []


def _assert_cannot_write(proc: subprocess.CompletedProcess, finals: list[Path]) -> str:
    """Exit 2, one stderr line ``hystctl: error: cannot write PATH: ...`` where PATH is
    one of the ``finals`` the user asked for (not a hidden temporary); return the line."""
    err = proc.stderr
    assert proc.returncode == 2, (proc.returncode, err[-3000:])
    assert "Traceback" not in err and "Exception ignored" not in err, err[-3000:]
    lines = err.splitlines()
    assert len(lines) == 1, err[-3000:]
    head = "hystctl: error: cannot write "
    assert lines[0].startswith(head), lines[0]
    named = lines[0][len(head):].split(": ", 1)[0]
    assert TMP_MARK not in named and named in {str(p) for p in finals}, lines[0][:400]
    return lines[0]


def _sim_argv(cfg: Path, out: Path, *extra: str) -> list:
    return ["simulate", "case-ii", cfg, "--controller", "h2", "--out", out, *extra]


@dataclasses.dataclass
class Setup:
    cfg_a: Path
    cfg_b: Path
    pi: Path
    a: dict[str, bytes]
    b: dict[str, bytes]
    a_dir: Path


@pytest.fixture(scope="module")
def refs(tmp_path_factory: pytest.TempPathFactory) -> Setup:
    """Configs of runs A and B (each with the PI as its h2 controller) and the outputs of
    each run made separately (the two at once: 2 cores)."""
    root = tmp_path_factory.mktemp("refs")
    cfgs = {}
    for name, loop in (("a", {}), ("b", {"loop": {"bias_field": B_BIAS}})):
        folder = root / f"cfg-{name}"
        folder.mkdir()
        write_pi(folder / "synth-h2-ii.h5")
        cfgs[name] = write_config(folder, checks=FAST_CHECKS, **loop)
    procs = [subprocess.Popen([sys.executable, "-c", CLI,
                               *map(str, _sim_argv(cfgs[n], root / n / "sim.h5"))],
                              cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
             for n in ("a", "b")]
    for p in procs:
        _, err = p.communicate(timeout=180)
        assert p.returncode == 0, err.decode()[-3000:]
    outs = {n: {f: (root / n / f).read_bytes() for f in OUTPUTS} for n in ("a", "b")}
    for f in OUTPUTS:  # the precondition of points 6 and 7: A and B tell apart by bytes
        assert outs["a"][f] != outs["b"][f], f
    return Setup(cfgs["a"], cfgs["b"], cfgs["a"].parent / "synth-h2-ii.h5", outs["a"],
                 outs["b"], root / "a")


@pytest.fixture(scope="module")
def synth_data(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A 7-file diagnose data set (seed 1) and the quick config of
    tests/test_cli_diagnose.py (one cause, 16 points: diagnose in ~5 s, not minutes)."""
    root = tmp_path_factory.mktemp("synth")
    proc = _run(CLI, ["diagnose-synth", root / "data", "--seed", "1"])
    assert proc.returncode == 0, proc.stderr[-3000:]
    quick = root / "quick.yaml"
    quick.write_text("diagnose:\n  quadrature_points: 16\n  causes: [sensor_delay]\n")
    return root / "data", quick



# --- 1: every OSError of a write is one "cannot write PATH" line, no temporary left ---
@pytest.mark.parametrize("err", [errno.ENOSPC, errno.EFBIG, errno.EROFS, errno.EIO])
def test_write_oserror_is_one_output_path_error_and_no_temporary(tmp_path: Path,
                                                                 err: int) -> None:
    # Defect covered: an OSError in the middle of an atomic write escaping as a
    # traceback, or leaving the hidden temporary (or a half-written final file) behind;
    # the old file must stay as it was.  The errnos: a full disk, a size limit, a folder
    # turned read-only, a failing device.
    old = tmp_path / "old.txt"
    old.write_text("old")
    with pytest.raises(OutputPathError) as caught:
        with atomic_path(old) as tmp:
            tmp.write_text("new, partial")
            raise OSError(err, os.strerror(err))  # as f.write raises it: no file name
    text = str(caught.value)
    assert "\n" not in text and text.startswith(f"cannot write {old}: {os.strerror(err)}; ")
    assert old.read_text() == "old"
    assert sorted(os.listdir(tmp_path)) == ["old.txt"]


def test_full_disk_in_a_staged_set_names_the_output(
        synth_data: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    # Defect covered: a write inside a staged set that does not go through atomic_path
    # (diagnose writes summary.md with Path.write_text into its temporary) escaping as a
    # bare OSError: write() errors carry no file name, so the line named no path at all
    # ("hystctl: error: No space left on device; ...").  The disk fills while
    # summary.md is written (its PNGs, written before it, are all larger, so a
    # file-size limit cannot single it out: hence the patch).
    real = Path.write_text

    def full_disk(self: Path, *args: object, **kwargs: object) -> int:
        if self.name.startswith(f".summary.md{TMP_MARK}"):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", full_disk)
    data, quick = synth_data
    out = tmp_path / "out"
    err = one_line_exit_2(capsys, ["diagnose", str(data), str(quick), "--out",
                                   str(out)])
    assert err.startswith(f"hystctl: error: cannot write {out}"), err
    assert "No space left on device" in err and TMP_MARK not in err, err
    assert _files_under(out) == []


# --- 2: a file-size limit: exit 2 and one line, never SIGXFSZ or a crash ---------------
#: The limit of ``ulimit -f 8`` [bytes]: below every output of simulate (PNGs ~70-120 kB,
#: HDF5 ~900 kB) and diagnose (~6 kB-670 kB), so the first file written hits it.
FSIZE = 8192

#: The limit for report [bytes]: its Markdown of one simulation is ~4.3 kB, under 8 KiB.
REPORT_FSIZE = 1024


@pytest.mark.parametrize("command", ["simulate", "diagnose", "report"])
def test_file_size_limit_is_one_line_exit_2_and_leaves_no_file(
        refs: Setup, synth_data: tuple[Path, Path], tmp_path: Path, command: str) -> None:
    # Defect covered: SIGXFSZ killing the process (exit 153), the HDF5 library crashing
    # on its way out (139 / 135), tracebacks, a message naming a hidden temporary
    # instead of the output, or a temporary / partial file left in the output folder.
    out = tmp_path / "out"
    limit = FSIZE
    if command == "simulate":
        argv, finals = _sim_argv(refs.cfg_a, out / "sim.h5"), [out / n for n in OUTPUTS]
    elif command == "diagnose":
        data, quick = synth_data
        argv = ["diagnose", data, quick, "--out", out]
        finals = [out / n for n in ("diagnose.h5", "summary.md", *FIGURES)]
    else:
        out.mkdir()
        shutil.copy(refs.a_dir / "sim.h5", out / "sim-case-ii-h2.h5")
        argv, finals, limit = ["report", out, "--out", out / "report.md"], \
            [out / "report.md"], REPORT_FSIZE
    before = _files_under(out)
    proc = _run(CLI, argv, fsize=limit)
    _assert_cannot_write(proc, finals)
    assert _files_under(out) == before  # neither a final file nor a temporary


# --- 3: the output folder turns read-only mid-run -------------------------------------
@pytest.mark.parametrize("where", ["every rename", "the commit"])
def test_read_only_folder_mid_run_is_one_line_and_no_temporary(
        refs: Setup, tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch, where: str) -> None:
    # Defect covered: EROFS from the rename escaping (traceback / "internal error"),
    # naming a hidden temporary, or leaving temporaries.  "every rename": the folder is
    # read-only from the first rename on (the HDF5 temporary being finished); "the
    # commit": only the renames onto the final names fail (commit_set).
    out = tmp_path / "out"
    out.mkdir()
    real = os.replace

    def read_only(src: object, dst: object, *args: object, **kwargs: object) -> None:
        if where == "every rename" or Path(os.fspath(dst)).name in OUTPUTS:
            raise OSError(errno.EROFS, "Read-only file system")
        real(src, dst, *args, **kwargs)

    monkeypatch.setattr(os, "replace", read_only)
    err = one_line_exit_2(capsys, [str(a) for a in _sim_argv(refs.cfg_a, out / "sim.h5")])
    assert f"cannot write {out / 'sim.h5'}: Read-only file system" in err, err
    assert _files_under(out) == []


# --- 4: an --out name over the file system's name limit ------------------------------
@pytest.mark.parametrize(("stem_chars", "folder_exists"),
                         [(296, True), (296, False), (240, True)])
@pytest.mark.usefixtures("no_numerics")
def test_overlong_out_name_is_refused_before_any_work(
        refs: Setup, tmp_path: Path, capsys: pytest.CaptureFixture[str],
        stem_chars: int, folder_exists: bool) -> None:
    # Defect covered: a name over NAME_MAX (255 bytes on ext4 / tmpfs, read with
    # pathconf) failing as a bare ENAMETOOLONG without the option or the limit, or one
    # whose hidden temporary is over it (240 + ".h5" = 243 bytes, under the limit, but
    # its temporary ".<name>.hystctl-tmp-<pid>-<8 hex>.h5" is about 275) accepted and
    # failing only after the computation (no_numerics fails the test if it starts).
    # 296 + ".h5" is the 299-byte name of the brief, in an existing folder (stat gives
    # ENAMETOOLONG) and in a missing one (stat gives ENOENT at the folder first).
    limit = os.pathconf(tmp_path, "PC_NAME_MAX")
    folder = tmp_path / "out"
    if folder_exists:
        folder.mkdir()
    out = folder / ("a" * stem_chars + ".h5")
    err = one_line_exit_2(capsys, [str(a) for a in _sim_argv(refs.cfg_a, out)])
    assert "--out" in err and str(out) in err and f"{limit}-byte" in err, err[:600]
    assert _files_under(folder) == [] and folder.exists() == folder_exists


# --- 5: a FIFO where an output goes ----------------------------------------------------
@pytest.mark.parametrize("fifo_name", ["sim.h5", "sim-loops.png"])
def test_fifo_output_is_refused_and_stays_a_fifo(refs: Setup, tmp_path: Path,
                                                  fifo_name: str) -> None:
    # Defect covered: a non-regular --out (or figure beside it) replaced by a regular
    # file, or opened for writing (which blocks forever on a FIFO without a reader).
    # A FIFO made here, never a real device node: as root a wrong product would
    # replace a system file.  A subprocess with a timeout, so a hang is a failure.
    fifo = tmp_path / fifo_name
    os.mkfifo(fifo)
    proc = _run(CLI, _sim_argv(refs.cfg_a, tmp_path / "sim.h5"), timeout=120)
    assert proc.returncode == 2, proc.stderr[-3000:]
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("hystctl: error: --out "), proc.stderr
    assert str(fifo) in lines[0] and "not a regular file" in lines[0], lines[0]
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert sorted(os.listdir(tmp_path)) == [fifo_name]


# --- 6: a SIGKILL at every rename point of simulate -----------------------------------
#: (what, output): the old file gone, the new file renamed in (a new inode under the
#: name), the output's temporary created.
MOMENTS = [(what, name) for what in ("gone", "new", "temporary") for name in OUTPUTS]


def _restore(folder: Path, files: dict[str, bytes]) -> dict[str, int]:
    """``folder`` holding exactly ``files`` (new inodes); return their inodes."""
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir()
    for name, data in files.items():
        (folder / name).write_bytes(data)
    return {e.name: e.inode() for e in os.scandir(folder)}


def _seen(what: str, name: str, pid: int, now: dict[str, int],
          inodes: dict[str, int]) -> bool:
    """Whether the folder listing ``now`` (name -> inode) shows the moment."""
    if what == "gone":
        return name not in now
    if what == "new":
        return now.get(name, inodes[name]) != inodes[name]
    return any(n.startswith(f".{name}{TMP_MARK}{pid}-") for n in now)


def _kill_at(cfg: Path, jobs: list[tuple[Path, tuple[str, str]]],
             inodes: dict[Path, dict[str, int]]) -> None:
    """Start one slowed run B per (folder, moment) of ``jobs``, all at once; SIGKILL each
    the moment its moment is seen in its folder."""
    procs = {folder: subprocess.Popen(
        [sys.executable, "-c", SLOW_CLI, *map(str, _sim_argv(cfg, folder / "sim.h5"))],
        cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
        env={**os.environ, "HW_SLOW_DIR": str(folder)}) for folder, _ in jobs}
    waiting = dict(jobs)
    try:
        deadline = time.monotonic() + 150
        while waiting and time.monotonic() < deadline:
            for folder, (what, name) in list(waiting.items()):
                proc = procs[folder]
                now = {e.name: e.inode() for e in os.scandir(folder)}
                if _seen(what, name, proc.pid, now, inodes[folder]):
                    proc.send_signal(signal.SIGKILL)
                    del waiting[folder]
                elif proc.poll() is not None:
                    pytest.fail(f"run B ended before {(what, name)}: "
                                f"{proc.stderr.read().decode()[-3000:]}")
            time.sleep(0.0005)
        assert not waiting, f"never seen: {waiting}"
    finally:
        for proc in procs.values():
            proc.kill()
            proc.wait()
            proc.stderr.close()
    for folder, moment in jobs:
        assert procs[folder].returncode == -signal.SIGKILL, (moment, procs[folder].returncode)


def _run_of(folder: Path, refs: Setup) -> dict[str, str]:
    """For each final name present, the run it is from: 'A', 'B' or '?' (neither)."""
    out = {}
    for name in OUTPUTS:
        path = folder / name
        if not path.exists():
            continue
        data = path.read_bytes()
        if data == refs.a[name]:
            out[name] = "A"
        elif name.endswith(".png"):
            out[name] = "B" if data == refs.b[name] else "?"
        else:  # an HDF5 differs from its reference in its creation time: the bias point
            bias = read_result(path)["config"]["loop"]["bias_field"]
            out[name] = {0.0: "A", B_BIAS: "B"}.get(bias, "?")
    return out


@pytest.mark.slow  # 20-35 s: nine real kills; make all runs it (make test-slow)
def test_sigkill_at_every_commit_step_never_mixes_two_runs(refs: Setup,
                                                           tmp_path: Path) -> None:
    # Defect covered: a commit order (or no commit of the set at all) after which a kill
    # leaves run B's result beside run A's figures, or a figure of each run, or an
    # anchor (the HDF5 result) without its figures.  Nine kills (3 moments x 3 files),
    # the three of a moment at once in three folders (~10 s a moment on 2 cores), and a
    # last run without kill.
    for what in ("gone", "new", "temporary"):
        jobs = [(tmp_path / f"{what}-{name}", (what, name)) for name in OUTPUTS]
        inodes = {folder: _restore(folder, refs.a) for folder, _ in jobs}
        _kill_at(refs.cfg_b, jobs, inodes)
        for folder, moment in jobs:
            runs = _run_of(folder, refs)
            assert set(runs.values()) in ({"A"}, {"B"}, set()), (moment, runs)
            if "sim.h5" in runs:  # the anchor comes last: with it, the whole set
                assert set(runs) == set(OUTPUTS), (moment, runs)
                assert "series" in read_result(folder / "sim.h5")
            for name in runs:
                if name.endswith(".png"):
                    assert (folder / name).read_bytes().endswith(PNG_END), (moment, name)
    folder = tmp_path / "last"
    _restore(folder, refs.a)
    proc = _run(CLI, _sim_argv(refs.cfg_b, folder / "sim.h5"))
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert _run_of(folder, refs) == dict.fromkeys(OUTPUTS, "B")
    assert _temporaries(folder) == []


# --- 7: two writers to one --out at once ----------------------------------------------
def test_two_writers_to_one_out_leave_one_runs_set(refs: Setup, tmp_path: Path) -> None:
    # Defect covered: two runs committing into one folder interleaved (A's result beside
    # B's figures, or one failing on the other's removed file).  The folder holds an
    # old set; both runs are slowed and meet at a barrier just before their commits, so
    # the commits overlap (each lasts > 0.3 s: 6 held calls x 2 x 30 ms).  Without the
    # folder lock this fails (checked by replacing commit_set's lock with a no-op).
    folder, barrier = tmp_path / "both", tmp_path / "barrier"
    _restore(folder, refs.a)
    barrier.mkdir()
    env = {**os.environ, "HW_SLOW_DIR": str(folder), "HW_BARRIER": str(barrier)}
    procs = [subprocess.Popen([sys.executable, "-c", SLOW_CLI,
                               *map(str, _sim_argv(cfg, folder / "sim.h5"))],
                              cwd=REPO, env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE)
             for cfg in (refs.cfg_a, refs.cfg_b)]
    for p in procs:
        _, err = p.communicate(timeout=180)
        assert p.returncode == 0, err.decode()[-3000:]
    assert len(os.listdir(barrier)) == 2  # both reached the barrier
    runs = _run_of(folder, refs)
    assert set(runs) == set(OUTPUTS) and len(set(runs.values())) == 1, runs
    assert "?" not in runs.values() and (folder / "sim.h5").read_bytes() != refs.a["sim.h5"]
    assert _temporaries(folder) == []


# --- 8: a compressed-HDF5 bomb as --model -----------------------------------------------
def test_compressed_hdf5_bomb_is_refused_quickly_in_little_memory(refs: Setup,
                                                                  tmp_path: Path) -> None:
    # Defect covered: reading a small file whose unwritten gzip datasets decode to
    # 8 x 256 MiB = 2 GiB (over the 1 GiB input limit: a quarter of the 4 GiB memory
    # limit).  Bounds: 1 GiB peak RSS, the discriminating one (the interpreter with numpy
    # / scipy / h5py / matplotlib is ~0.3 GiB; decoding one dataset alone would add
    # 0.25 GiB, all of them 2 GiB), and 30 s inside main, a hang guard only: the refusal
    # takes ~0.1 s once imported, but decoding all eight unwritten datasets takes only
    # ~4 s (0.54 s per 256 MiB measured), and main took 5.3 s on a loaded 2-core machine
    # with a cold numba cache, so a tight time bound would test the machine, not the code.
    bomb = tmp_path / "bomb.h5"
    with h5py.File(bomb, "w") as f:
        f.attrs["hystctl_version"] = "0.1.0"
        f.attrs["command"] = "fit"
        for k in range(8):
            f.create_dataset(f"d{k}", shape=(2**25,), dtype="f8", compression="gzip",
                             chunks=(2**20,))
    assert bomb.stat().st_size < 80_000
    out = tmp_path / "out" / "sim.h5"
    proc = _run(MEASURED_CLI, [*_sim_argv(refs.cfg_a, out), "--model", bomb])
    assert proc.returncode == 2, proc.stderr[-3000:]
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("hystctl: error: "), proc.stderr[-3000:]
    assert str(bomb) in lines[0] and "decode" in lines[0], lines[0]
    seconds, maxrss_kib = proc.stdout.split()[-2:]
    assert float(seconds) < 30.0
    assert int(maxrss_kib) * 1024 < 2**30, maxrss_kib
    assert not out.parent.exists()


# --- 9: a result that claims a newer hystctl ---------------------------------------------
def _newer(src: Path, dst: Path) -> Path:
    shutil.copy(src, dst)
    with h5py.File(dst, "a") as f:
        f.attrs["hystctl_version"] = "99.0.0"
    return dst


def _fit_result(path: Path) -> Path:
    """A minimal ``hystctl fit`` result: what fit.tree writes under ``model`` (the
    HEMParameters, field by field) and the config's quadrature; nothing else is read."""
    return write_result(path, {"model": {"@attrs": dataclasses.asdict(TERFENOL_D)}},
                        {"quadrature": {"coercive_points": 16, "interaction_points": 16}},
                        1, "fit")


def test_result_from_a_newer_version_is_refused(refs: Setup, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    # Defect covered: a file whose layout this version may not know (hystctl_version
    # 99.0.0 > the running 0.1.0) read as if it were its own -- by report (a simulate
    # result), by simulate's --controller-file (a PI synth result) and --model (a fit).
    results = tmp_path / "results"
    results.mkdir()
    sim = _newer(refs.a_dir / "sim.h5", results / "sim-case-ii-h2.h5")
    ctrl = _newer(refs.pi, tmp_path / "ctrl.h5")
    fit = _newer(_fit_result(tmp_path / "fit0.h5"), tmp_path / "fit.h5")
    out = tmp_path / "out" / "sim.h5"
    for argv, path in ((["report", results], sim),
                       ([*_sim_argv(refs.cfg_a, out), "--controller-file", ctrl], ctrl),
                       ([*_sim_argv(refs.cfg_a, out), "--model", fit], fit)):
        err = one_line_exit_2(capsys, [str(a) for a in argv])
        assert "newer" in err and str(path) in err, err
    assert not (results / "report.md").exists() and not out.parent.exists()


# --- 10: an edited model file -----------------------------------------------------------
def test_edited_model_parameter_is_one_line_exit_2(refs: Setup, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    # Defect covered: a parameter of the 'model' group replaced by a string or an array
    # reaching the numerics (exit 1, "internal error") instead of one line naming the
    # file.  The unedited file runs (exit 0), so the refusal is the edit's.
    fit = _fit_result(tmp_path / "fit.h5")
    out = tmp_path / "out" / "sim.h5"
    assert main([str(a) for a in [*_sim_argv(refs.cfg_a, out), "--model", fit]]) == 0
    capsys.readouterr()
    for k, bad in enumerate(["not a number", np.array([300.0, 301.0])]):
        edited = tmp_path / f"edited{k}.h5"
        shutil.copy(fit, edited)
        with h5py.File(edited, "a") as f:
            f["model"].attrs["coercive_field_mean"] = bad
        err = one_line_exit_2(capsys, [str(a) for a in
                                       [*_sim_argv(refs.cfg_a, out), "--model", edited]])
        assert str(edited) in err and "coercive_field_mean" in err, err
