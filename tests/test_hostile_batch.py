"""The run engine under attack: a store that verifies before it trusts, varied keys that
never vanish, batches that die with their parent, modes under any umask, and the small
CLI defects of the same audit.

Runs are the short closed loop of tests/test_batch.py (5 Hz stroke, 16 x 16 relays, a
PI controller file, every check off): a fraction of a second each, so the engine is what
is under test.
"""

from __future__ import annotations

import json
import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hystctl.cli import main
from hystctl.runs import RECORD_MAX_BYTES, START_METHOD_ENV, Store, record_digest
from hystctl.runs import results_of as without_timings
from tests.test_batch import _setup
from tests.test_hostile_input import one_line_exit_2

REPO = Path(__file__).resolve().parents[1]
CLI = "import sys; from hystctl.cli import main; sys.exit(main(sys.argv[1:]))"


def _sweep(config: Path, out: Path, values: str, *extra: str) -> list[str]:
    return ["sweep", "simulate", "case-ii", str(config), "--vary",
            f"loop.bias_field={values}", "--out", str(out), "--json", *extra]


def _table(summary: dict) -> list[dict]:
    """The sweep's rows without the machine's timings (what must not change)."""
    return [without_timings(r) for r in summary["runs"]]


def _records(store: Path) -> list[Path]:
    return sorted(p for p in store.rglob("*.json") if not p.name.startswith("."))


# --- 1. the store verifies ---------------------------------------------------------------
def test_tampered_records_are_recomputed_and_the_table_is_the_untouched_one(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # Five runs; then each record is damaged another way (the audit's list: a forged
    # number, a truncation, a FIFO, a link to /dev/zero, a link outside the store).
    config = _setup(tmp_path)
    out = tmp_path / "sweep"
    argv = _sweep(config, out, "0,2500,5000,7500,10000")
    assert main(argv) == 0
    first = json.loads(capsys.readouterr().out)
    assert first["computed"] == 5
    records = _records(out / "store")
    assert len(records) == 5
    forged, truncated, fifo, zero, outside = records
    record = json.loads(forged.read_text())
    record["summary"]["max_error_um"] = 0.000123  # the audit's forged peak
    forged.write_text(json.dumps(record))
    truncated.write_bytes(truncated.read_bytes()[:40])
    fifo.unlink()
    os.mkfifo(fifo)
    zero.unlink()
    zero.symlink_to("/dev/zero")
    copy = tmp_path / "elsewhere.json"
    copy.write_bytes(outside.read_bytes())  # a valid record, but outside the store
    outside.unlink()
    outside.symlink_to(copy)

    started = time.monotonic()
    assert main(argv) == 0
    took = time.monotonic() - started
    captured = capsys.readouterr()
    again = json.loads(captured.out)
    assert took < 60  # a FIFO or /dev/zero read would hang or grow without bound
    assert again["computed"] == 5 and again["reused"] == 0
    notes = [line for line in captured.err.splitlines() if line.startswith("hystctl: note:")]
    assert len(notes) == 5, captured.err  # one line per bad record
    for path in (forged, truncated, fifo, zero, outside):
        assert sum(str(path) in n for n in notes) == 1
    assert "digest" in next(n for n in notes if str(forged) in n)
    assert _table(again) == _table(first)
    for path in records:  # each is a verified regular file again
        assert stat.S_ISREG(os.lstat(path).st_mode)
        assert Store(out / "store").done(path.stem) is not None
    # a third run trusts them all
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out)["computed"] == 0


def test_a_record_of_the_wrong_shape_or_size_is_missing(tmp_path: Path) -> None:
    notes: list[str] = []
    store = Store(tmp_path, note=notes.append)
    key = "ab" + "0" * 62
    path = store.path(key)
    path.parent.mkdir(parents=True)
    good = {"key": key, "status": "done", "summary": {"x": 1}, "error": ""}
    good["digest"] = record_digest(good)
    bad_type = {**good, "summary": "not a mapping"}
    bad_type["digest"] = record_digest(bad_type)  # digest right, shape wrong
    other_key = {**good, "key": "cd" + "0" * 62}
    other_key["digest"] = record_digest(other_key)
    for body in (bad_type, other_key, [1, 2], "x" * 10):
        path.write_text(json.dumps(body))
        assert store.done(key) is None
    with open(path, "wb") as fh:  # sparse: over the bound without the disk
        fh.truncate(RECORD_MAX_BYTES + 1)
    assert store.done(key) is None
    assert len(notes) == 5 and "byte bound" in notes[-1]
    path.write_text(json.dumps(good))
    assert store.done(key) == good


# --- 2. a varied key never vanishes -------------------------------------------------------
def test_a_sweep_over_the_noise_seed_computes_one_run_per_seed(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    config = _setup(tmp_path)
    out = tmp_path / "seeds"
    assert main(["sweep", "simulate", "case-ii", str(config), "--vary",
                 "noise.seed=11,22,33", "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["computed"] == 3
    assert [r["seed"] for r in summary["runs"]] == [11, 22, 33]
    assert len({r["key"] for r in summary["runs"]}) == 3
    # both --vary noise.seed and --seeds set the seed: refused, by name
    err = one_line_exit_2(capsys, ["sweep", "simulate", "case-ii", str(config), "--vary",
                                   "noise.seed=11,22", "--seeds", "2", "--out",
                                   str(tmp_path / "both")])
    assert "noise.seed" in err and "--seeds" in err


def test_a_sweep_whose_runs_take_no_seed_computes_each_run_once(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    config = tmp_path / "synth.yaml"
    config.write_text("analysis:\n  points: 200\n")  # a short synthesis, as test_batch's
    assert main(["sweep", "synth", str(config), "--seeds", "3", "--out",
                 str(tmp_path / "synth"), "--json"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["computed"] == 1
    assert "take no seed" in captured.err and captured.err.count("\n") == 1


def test_every_varied_key_of_the_shipped_configs_changes_the_task_key() -> None:
    # Every scalar key of the shipped simulate config, changed, gives another task key:
    # nothing that changes a run is left out of its identity (the noise seed included).
    from hystctl.cli.batch import build_tasks
    from hystctl.experiments.simulate import SimulateConfig
    from hystctl.io.config import load_config, to_mapping

    base = to_mapping(load_config(SimulateConfig, REPO / "configs" / "simulate.yaml"))
    choices = {"case": "case-ii", "kind": "h2"}
    reference = build_tasks("simulate", choices, base, "simulate.yaml", {}, 1, None)[0].key
    changed = 0
    for section, values in base.items():
        if not isinstance(values, dict):
            continue
        for key, value in values.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)) or value == 0:
                continue
            new = value * 2 if isinstance(value, int) else value * 1.0001
            try:
                task = build_tasks("simulate", choices, base, "simulate.yaml",
                                   {f"{section}.{key}": [new]}, 1, None)[0]
            except Exception:  # noqa: BLE001 - a value the config refuses is no run
                continue
            assert task.key != reference, f"{section}.{key}"
            changed += 1
    assert changed >= 20  # the shipped config has some 30 numeric keys


# --- 3. batches die with their parent -----------------------------------------------------
def _children(pid: int) -> set[int]:
    found = set()
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            fields = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            found.add(int(entry))
    return found


def _workers(pid: int) -> set[int]:
    """The pool's worker processes of ``pid``: spawned (a ``multiprocessing`` command
    line) or forked (a copy of the parent's command line)."""
    parent = Path(f"/proc/{pid}/cmdline").read_bytes()
    found = set()
    for c in _children(pid):
        try:
            line = Path(f"/proc/{c}/cmdline").read_bytes()
        except OSError:
            continue
        if b"multiprocessing" in line or line == parent:
            found.add(c)
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["TERM", "KILL"])
def test_killing_the_sweep_parent_ends_its_workers(tmp_path: Path, sig: int) -> None:
    # Two hundred runs on two workers: the batch is still running when the parent is
    # killed (forked workers finish forty of these runs in about a second, and a SIGTERM
    # after the batch is the default action, not the batch's cleanup).
    config = _setup(tmp_path)
    values = ",".join(str(50 * k) for k in range(200))
    proc = subprocess.Popen([sys.executable, "-c", CLI, *_sweep(config, tmp_path / "s",
                                                                  values, "--workers", "2")],
                            cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        workers: set[int] = set()
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and len(workers) < 2:
            workers = _workers(proc.pid)
            time.sleep(0.05)
        assert len(workers) >= 2, "the workers never started"
        time.sleep(1.0)  # let them take up runs
        everyone = _children(proc.pid)
        assert proc.poll() is None, "the batch ended before the signal"
        proc.send_signal(sig)
        proc.wait(30)
        # the audit's check: 5 s later, nothing of the batch is alive (polled: a process
        # of ``everyone`` found dead stays dead, so the first empty poll decides)
        left = [p for p in everyone if _alive(p)]
        stop = time.monotonic() + 5.0
        while left and time.monotonic() < stop:
            time.sleep(0.05)
            left = [p for p in left if _alive(p)]
        assert not left
        err = proc.stderr.read().decode()
        if sig == signal.SIGTERM:
            assert proc.returncode == 128 + signal.SIGTERM, err
            assert "stopped by SIGTERM" in err and "Traceback" not in err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stderr.close()
    store = tmp_path / "s" / "store"
    assert not [p for p in store.rglob("*") if p.is_file() and not
                p.name.endswith(".json")]  # no half-written record under a final name
    for path in _records(store):
        assert Store(store).done(path.stem) is not None



def test_ending_the_workers_ends_the_pools_manager_thread() -> None:
    # The SIGTERM test above failed about 1 run in 8 on a loaded 2-core machine: a
    # manager thread still running at exit raced with CPython 3.11's exit hook for pools
    # and printed "Exception ignored ... Bad file descriptor".  The race needs an exit;
    # its precondition (the thread alive after the cleanup) is checked here directly:
    # without the join in ``_end_workers`` the thread is alive when it returns.
    import concurrent.futures as cf
    import multiprocessing

    from hystctl.runs.workers import _end_workers

    if "fork" not in multiprocessing.get_all_start_methods():
        pytest.skip("the race and this check are the forked pool's")
    pool = cf.ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("fork"))
    pool.submit(time.sleep, 30)
    manager = pool._executor_manager_thread
    time.sleep(0.5)  # the worker has taken the task
    _end_workers(pool)
    assert manager is not None and not manager.is_alive()


# --- 6. modes under any umask -------------------------------------------------------------
# the spawned form (the fallback start method, HYSTCTL_START_METHOD=spawn) is slow: 10 s
@pytest.mark.parametrize("method", ["fork", pytest.param("spawn", marks=pytest.mark.slow)])
def test_nothing_created_is_group_or_world_writable_under_umask_000(tmp_path: Path,
                                                                     method: str) -> None:
    # spawned workers also make their numba cache folders (forked ones use the parent's)
    config = _setup(tmp_path)
    out = tmp_path / "umask"
    proc = subprocess.run([sys.executable, "-c", CLI, *_sweep(config, out, "0,10000",
                                                               "--workers", "2")],
                          cwd=REPO, capture_output=True, preexec_fn=lambda: os.umask(0),
                          timeout=300, env={**os.environ, START_METHOD_ENV: method})
    assert proc.returncode == 0, proc.stderr.decode()
    made = [out, *out.rglob("*")]
    assert len(made) > 5
    assert any("numba-cache" in str(p) for p in made) == (method == "spawn")
    for path in made:
        mode = stat.S_IMODE(os.lstat(path).st_mode)
        assert mode & 0o022 == 0, (path, oct(mode))
        assert mode == (0o755 if path.is_dir() else 0o644) or "numba-cache" in str(path), \
            (path, oct(mode))


# --- 9. the small ones --------------------------------------------------------------------
def test_duplicate_yaml_keys_are_refused(tmp_path: Path, capsys) -> None:
    path = tmp_path / "dup.yaml"
    path.write_text("loop:\n  control_rate: 20000\n  control_rate: 40000\n")
    err = one_line_exit_2(capsys, ["simulate", "case-ii", str(path)])
    assert "'control_rate' given twice" in err and "line 3" in err


def test_threads_without_a_value_is_refused(capsys) -> None:
    err = one_line_exit_2(capsys, ["info", "--threads"])
    assert "--threads needs a value" in err
    err = one_line_exit_2(capsys, ["--threads", "--json", "info"])
    assert "--threads needs a value" in err


def test_the_worker_count_is_capped_by_the_cores(tmp_path: Path, capsys) -> None:
    from hystctl.runs import available_cores, capped_workers

    notes: list[str] = []
    assert capped_workers(100000, notes.append) == available_cores()
    assert len(notes) == 1 and "--workers 100000" in notes[0]
    assert capped_workers(1, notes.append) == 1 and len(notes) == 1


def test_the_blas_attribute_is_sorted() -> None:
    from hystctl.runtime import numerics_provenance

    listed = numerics_provenance()["blas"].split("; ")
    assert listed == sorted(listed)


# --- 4. a file-size limit, and 6. bad Dask addresses, through the CLI ---------------------
def test_a_sweep_under_a_file_size_limit_is_one_line_and_leaves_no_partial_record(
        tmp_path: Path) -> None:
    # The audit's `ulimit -f` sweep died by segfault after an 87-line traceback.  8 KiB:
    # a record (~2 kB) fits, the sweep's HDF5 table does not.
    import resource

    config = _setup(tmp_path)
    out = tmp_path / "limited"

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (8192, 8192))

    proc = subprocess.run([sys.executable, "-c", CLI, *_sweep(config, out, "0,10000",
                                                               "--workers", "2")],
                          cwd=REPO, capture_output=True, preexec_fn=limit, timeout=300)
    err = proc.stderr.decode()
    assert proc.returncode == 2, err
    assert err.count("\n") == 1 and err.startswith("hystctl: error: cannot write "), err
    assert not [p for p in out.rglob("*") if ".hystctl-tmp-" in p.name]
    for path in _records(out / "store"):  # what is there is whole and verifies (a run
        record = json.loads(path.read_text())  # may have failed under the limit)
        assert record["key"] == path.stem and record["digest"] == record_digest(record)


@pytest.mark.parametrize("address", ["garbage", "tcp://[::1", "inproc://nowhere"])
def test_a_bad_scheduler_is_one_line_before_any_run(tmp_path: Path, capsys,
                                                   address: str) -> None:
    config = _setup(tmp_path)
    out = tmp_path / "dask"
    err = one_line_exit_2(capsys, _sweep(config, out, "0", "--scheduler", address))
    assert repr(address)[1:-1] in err and "tcp://HOST:PORT" in err
    assert not (out / "store").exists()


def test_a_bad_scheduler_variable_is_one_line(tmp_path: Path, capsys, monkeypatch) -> None:
    monkeypatch.setenv("HYSTCTL_SCHEDULER", "::garbage::")
    config = _setup(tmp_path)
    err = one_line_exit_2(capsys, _sweep(config, tmp_path / "env", "0"))
    assert "HYSTCTL_SCHEDULER" in err
