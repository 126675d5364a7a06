"""The run engine (hystctl.runs) and ``hystctl sweep`` (issue 14).

Runs here are the short closed loop of tests/test_cli_simulate (5 Hz stroke, 16 x 16
relays, a PI controller file) with every check off, so each takes a fraction of a
second; the engine is what is under test.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from hystctl.cli import main
from hystctl.io.hdf5 import read_result
from hystctl.plaindata import jsonable
from hystctl.results.table import read_rows
from hystctl.runs import DONE, FAILED, Store, Task, results_of, run_batch
from tests.test_cli_simulate import write_config, write_pi
from tests.test_hostile_input import one_line_exit_2

QUICK = {"checks": {"halved_step": False, "no_tone": False, "settled": False,
                    "ensemble": "never"}}


def _setup(tmp_path: Path) -> Path:
    """A short simulate config whose controllers folder holds a PI as the H2 design."""
    write_pi(tmp_path / "synth-h2-ii.h5")
    return write_config(tmp_path, **QUICK)


def _sweep(config: Path, out: Path, *extra: str) -> list[str]:
    return ["sweep", "simulate", "case-ii", str(config), "--vary",
            "loop.bias_field=0,10000", "--seeds", "2", "--out", str(out), "--json", *extra]


def _tasks(tmp_path: Path) -> list[Task]:
    """The tasks of the sweep above, built the way the command builds them."""
    from hystctl.cli.batch import build_tasks
    from hystctl.experiments.simulate import SimulateConfig
    from hystctl.io.config import load_config, to_mapping
    from hystctl.io.controller import read_controller
    from hystctl.runs import controller_record

    config = _setup(tmp_path)
    base = to_mapping(load_config(SimulateConfig, config))
    ctrl = controller_record(read_controller(tmp_path / "synth-h2-ii.h5"))
    return build_tasks("simulate", {"case": "case-ii", "kind": "h2"}, base, str(config),
                       {"loop.bias_field": [0.0, 1.0e4]}, 2, ctrl)


def test_task_keys_follow_what_the_run_depends_on(tmp_path: Path) -> None:
    tasks = _tasks(tmp_path)
    keys = {t.key for t in tasks}
    assert len(keys) == len(tasks) == 4  # every (value, seed) is its own run
    again = _tasks(tmp_path)
    assert [t.key for t in again] == [t.key for t in tasks]  # deterministic
    moved = Task(tasks[0].command, tasks[0].choices, {**tasks[0].config, "noise": {
        **tasks[0].config["noise"], "amplitude": 1e-6}}, tasks[0].seed, {},
        tasks[0].controller)
    assert moved.key != tasks[0].key


@pytest.mark.slow
def test_a_dask_cluster_gives_the_records_local_processes_give(tmp_path: Path) -> None:
    # A real dask.distributed LocalCluster with two worker processes against two local
    # worker processes: the records (every summary value) are bit-identical.
    from distributed import LocalCluster

    tasks = _tasks(tmp_path)
    tasks.append(tasks[0])  # the same run asked for twice is run once, on either executor
    local = run_batch(tasks, Store(tmp_path / "local"), workers=2)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        remote = run_batch(tasks, Store(tmp_path / "dask"),
                           scheduler=cluster.scheduler_address)
    assert local.computed == remote.computed == 4
    assert local.records[4] == local.records[0] and remote.records[4] == remote.records[0]
    assert all(r["status"] == DONE for r in local.records)
    # every value but the wall-clock ratio (TIMING_KEYS), compared as exact JSON text
    assert json.dumps([results_of(r["summary"]) for r in local.records], sort_keys=True) == \
        json.dumps([results_of(r["summary"]) for r in remote.records], sort_keys=True)


@pytest.mark.slow
def test_sweep_through_the_scheduler_option(tmp_path: Path, capsys) -> None:
    # The CLI path of the test above (slow: a second cluster start and numba cache seeding
    # per worker), with the figure and the table.
    from distributed import LocalCluster

    config = _setup(tmp_path)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        assert main(_sweep(config, tmp_path / "d", "--scheduler",
                           cluster.scheduler_address)) == 0
    remote = json.loads(capsys.readouterr().out)
    assert main(_sweep(config, tmp_path / "l", "--workers", "2")) == 0
    local = json.loads(capsys.readouterr().out)
    assert remote["executor"].startswith("dask") and local["executor"] == "2 local worker(s)"
    assert [results_of(r) for r in remote["runs"]] == [results_of(r) for r in local["runs"]]
    assert remote["failed"] == 0
    for run in remote["runs"]:
        assert {"loop.bias_field", "seed", "status", "max_error_um"} <= set(run)
    rows = read_rows(read_result(tmp_path / "d" / "sweep.h5")["rows"])
    assert [r["max_error_um"] for r in rows] == [r["max_error_um"] for r in remote["runs"]]
    assert (tmp_path / "d" / "sweep-loop_bias_field.png").stat().st_size > 0


@pytest.mark.slow
def test_a_killed_batch_resumes_with_only_the_missing_runs(tmp_path: Path) -> None:
    # SIGKILL a real `hystctl sweep` once some records are stored; the rerun computes
    # only the missing runs and its table equals an uninterrupted run's.  Slow: three
    # CLI processes, each compiling the loop's kernels in a fresh clone.
    config = _setup(tmp_path)
    argv = [str(Path(sys.executable).parent / "hystctl"), "sweep", "simulate", "case-ii",
            str(config),
            "--vary", "loop.bias_field=0,5000,10000,15000,20000,25000", "--seeds", "2",
            "--json"]
    killed = tmp_path / "killed"
    proc = subprocess.Popen([*argv, "--out", str(killed)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, env={**os.environ, "CI": "1"})
    store = killed / "store"
    deadline = time.time() + 120
    while (time.time() < deadline and proc.poll() is None
           and len(list(store.rglob("*.json"))) < 3):
        time.sleep(0.05)
    assert proc.poll() is None, "the sweep ended before it could be killed"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    kept = len(list(store.rglob("*.json")))
    assert 3 <= kept < 12
    rerun = subprocess.run([*argv, "--out", str(killed)], capture_output=True, text=True,
                           check=True)
    resumed = json.loads(rerun.stdout)
    assert resumed["computed"] == 12 - kept and resumed["reused"] == kept
    whole = subprocess.run([*argv, "--out", str(tmp_path / "whole")], capture_output=True,
                           text=True, check=True)
    assert [results_of(r) for r in json.loads(whole.stdout)["runs"]] == \
        [results_of(r) for r in resumed["runs"]]


def test_failed_runs_are_recorded_and_the_exit_code_says_so(tmp_path: Path, capsys) -> None:
    # 300 Hz: the sampled loop is unstable, which simulate refuses; the other run goes on.
    config = _setup(tmp_path)
    code = main(["sweep", "simulate", "case-ii", str(config), "--vary",
                 "loop.control_rate=20000,300", "--out", str(tmp_path / "o"), "--json"])
    summary = json.loads(capsys.readouterr().out)
    assert code == 4 and summary["failed"] == 1
    bad = [r for r in summary["runs"] if r["status"] == FAILED]
    assert len(bad) == 1 and bad[0]["loop.control_rate"] == 300
    assert "SimulationError" in bad[0]["error"]
    rows = read_rows(read_result(tmp_path / "o" / "sweep.h5")["rows"])
    assert [r["status"] for r in rows] == [DONE, FAILED]


def test_bad_sweep_input_is_one_line_exit_2(tmp_path: Path, capsys) -> None:
    config = _setup(tmp_path)
    cases = [
        (["sweep", "invert", str(config)], "not batchable"),
        (["sweep", "diagnose", "--generator", "xx"], "--generator 'xx'"),
        (["sweep", "diagnose", "--data", str(tmp_path / "missing.csv")], "missing.csv"),
        (["sweep", "simulate", "case-ii", str(config), "--vary", "loop.bias_field"],
         "give KEY=V1,V2"),
        (["sweep", "simulate", "case-ii", str(config), "--vary", "loop.bias_fild=0,1"],
         "unknown key 'bias_fild'"),
        (["sweep", "simulate", "case-ii", str(config), "--vary", "loop.control_rate=abc"],
         "loop.control_rate"),
        (["sweep", "simulate", "case-ii", str(config), "--vary", "nosuch.key=1"],
         "no section 'nosuch'"),
        (["sweep", "simulate", "case-ii", str(config), "--seeds", "0"], "--seeds"),
    ]
    for argv, needle in cases:
        err = one_line_exit_2(capsys, [*argv, "--out", str(tmp_path / "bad")])
        assert needle in err, err
    assert not (tmp_path / "bad" / "sweep.h5").exists()


def test_sweep_runs_synth_too(tmp_path: Path, capsys) -> None:
    cfg = tmp_path / "synth.yaml"
    cfg.write_text(yaml.safe_dump({"analysis": {"points": 200}}))
    assert main(["sweep", "synth", str(cfg), "--vary", "weights.control=5e-6,1e-5",
                 "--out", str(tmp_path / "s"), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    gammas = [r["gamma"] for r in summary["runs"]]
    assert len(gammas) == 2 and gammas[0] != gammas[1]


@pytest.mark.parametrize("text,value", [("1e4", 1.0e4), ("3", 3), ("null", None),
                                        ("true", True), ("algorithm1", "algorithm1")])
def test_vary_values_are_parsed_as_numbers_where_they_are(text, value) -> None:
    from hystctl.cli.batch import parse_value

    assert parse_value(text) == value


def test_the_mismatch_study_gives_the_same_rows_through_the_engine(tmp_path: Path,
                                                                  capsys) -> None:
    # The study's own in-process runner against the CLI, whose runs go through the run
    # engine (in the process too: worker processes are the LocalCluster test's subject):
    # the same draws, the same metrics; a repeated study reuses every stored run (the
    # nominal one and the 4 draws).
    from hystctl.experiments import study as st
    from hystctl.experiments.simulate import SimulateConfig
    from hystctl.io.config import load_config
    from hystctl.io.controller import read_controller

    sim = _setup(tmp_path)
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump({"simulate_config": str(sim),
                                     "mismatch": {"draws": 4, "end_time": 0.6}}))

    def rows(*extra: str) -> list[dict]:
        out = tmp_path / f"mm{len(extra)}.h5"
        assert main(["study", "mismatch", str(study), "--out", str(out), "--json",
                     *extra]) == 0
        return json.loads(capsys.readouterr().out)["rows"]

    engine = rows("--workers", "1")
    serial = st.run_mismatch(load_config(st.StudyConfig, study),
                             load_config(SimulateConfig, sim),
                             read_controller(tmp_path / "synth-h2-ii.h5")).rows
    assert [results_of(r) for r in engine] == [results_of(jsonable(r)) for r in serial]
    store = tmp_path / "store"
    assert len(list(store.rglob("*.json"))) == 5
    again = rows("--workers", "1", "--scheduler", "")
    assert again == engine


@pytest.mark.slow
def test_the_robust_search_runs_its_designs_through_the_engine(tmp_path: Path,
                                                               capsys) -> None:
    # Two candidates (the config itself, one seeded draw) x two kinds, three mismatch
    # draws each, on the short loop: every design is a content-addressed engine task, so
    # the repeated search computes nothing.
    sim = _setup(tmp_path)
    synth = tmp_path / "synth.yaml"
    synth.write_text(yaml.safe_dump({"analysis": {"points": 200}}))
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump({
        "simulate_config": str(sim), "mismatch": {"end_time": 0.6},
        "robust": {"synth_config": str(synth), "candidates": 2, "draws": 3,
                   "ranges": {"weights.sensor_tone.gain": ["1.0e-6", "1.0e-5"]}}}))
    argv = ["study", "robust", str(study), "--out", str(tmp_path / "study-robust.h5"),
            "--json"]
    assert main(argv) == 0
    first = json.loads(capsys.readouterr().out)
    rows = first["rows"]
    assert [(r["candidate"], r["controller"]) for r in rows] == [
        (0, "h2"), (0, "hinf"), (1, "h2"), (1, "hinf")]
    assert "weights.sensor_tone.gain" not in rows[0]
    assert 1e-6 <= rows[2]["weights.sensor_tone.gain"] <= 1e-5
    for r in rows:
        assert r["draws"] == 3 and 0.0 <= r["fraction_meeting_tolerance"] <= 1.0
    assert first["baseline_fraction_h2"] == rows[0]["fraction_meeting_tolerance"]
    designs = list((tmp_path / "store").rglob("*.json"))
    assert len(designs) == 4
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out)["rows"] == rows
    assert len(list((tmp_path / "store").rglob("*.json"))) == 4
    assert main(["report", str(tmp_path), "--out", str(tmp_path / "report.md")]) == 0
    assert "## A mismatch-robust design" in (tmp_path / "report.md").read_text()


def test_an_interrupted_batch_resumes_with_only_the_missing_runs(tmp_path: Path) -> None:
    # The in-process form of the SIGKILL test (which runs with the slow tests): the batch
    # is interrupted after its second stored run; the next batch computes only the two
    # missing ones and ends with the records of an uninterrupted batch.
    tasks = _tasks(tmp_path)
    store = Store(tmp_path / "store")
    done = []

    def stop_after_two(n: int) -> None:
        done.append(n)
        if len(done) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_batch(tasks, store, progress=stop_after_two)
    assert len(list((tmp_path / "store").rglob("*.json"))) == 2
    resumed = run_batch(tasks, store)
    assert (resumed.computed, resumed.reused) == (2, 2)
    whole = run_batch(tasks, Store(tmp_path / "whole"))
    assert [results_of(r["summary"]) for r in resumed.records] == \
        [results_of(r["summary"]) for r in whole.records]


@pytest.mark.slow
def test_sweep_fit_keys_its_runs_by_the_data_files_too(tmp_path: Path, capsys) -> None:
    # A fit of a data file: the task's key holds the file's SHA-256, so editing the file
    # makes a new run while the unchanged file reuses the stored one.
    from hystctl.experiments.fit import FitConfig, synthetic_experiments
    from hystctl.io.config import from_mapping
    from hystctl.io.data import write_experiment
    from tests.test_model_reference import QUICK_FIT

    quick = yaml.safe_load(QUICK_FIT)
    exps = synthetic_experiments(from_mapping(FitConfig, quick))
    data = tmp_path / "loop.csv"
    write_experiment(data, exps[0])
    cfg = tmp_path / "fit.yaml"
    cfg.write_text(yaml.safe_dump({**quick, "data": [str(data)]}))
    argv = ["sweep", "fit", str(cfg), "--vary", "fit.strain_weight=0.5",
            "--out", str(tmp_path / "o"), "--json"]
    assert main(argv) == 0
    first = json.loads(capsys.readouterr().out)
    assert first["computed"] == 1 and first["failed"] == 0
    assert first["runs"][0]["converged"] and first["runs"][0]["fit.strain_weight"] == 0.5
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out)["reused"] == 1
    write_experiment(data, exps[1])  # other data under the same name: a new run
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out)["computed"] == 1


def test_sweep_runs_diagnose_on_generated_sets(tmp_path: Path, capsys) -> None:
    # One generated set (sensor delay hidden, 200 samples a period, seed 0) diagnosed
    # through the engine: the row names the cause and scores it against what was hidden,
    # the table has the row, and the repeated sweep computes nothing.
    cfg = tmp_path / "diagnose.yaml"
    cfg.write_text(yaml.safe_dump({"synthetic": {"samples_per_cycle": 200}}))
    argv = ["sweep", "diagnose", str(cfg), "--vary", "synthetic.effect=sensor_delay",
            "--out", str(tmp_path / "d"), "--json"]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    (run,) = summary["runs"]
    assert run["synthetic.effect"] == run["hidden_effect"] == "sensor_delay"
    assert run["cause"] == "sensor_delay" and run["correct"] and not run["confusion"]
    assert run["sweep_row"]["seed"] == 0 and summary["failed"] == 0
    rows = read_rows(read_result(tmp_path / "d" / "sweep.h5")["rows"])
    assert rows[0]["cause"] == "sensor_delay"
    assert main(argv) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["computed"] == 0 and again["reused"] == 1


@pytest.mark.slow
def test_the_diagnosis_sweep_gives_the_same_rows_through_the_engine(tmp_path: Path) -> None:
    # The diagnosis sweep's sets diagnosed here, one after another, and on two worker
    # processes of the run engine: the same rows but the wall-clock seconds (a HEM and a
    # Jiles-Atherton set with a sensor delay, and a null set of each, 200 samples a period).
    from hystctl.diagnosis import sweep as sw
    from hystctl.runs import diagnosis_runner

    settings = sw.SweepSettings(effects=("sensor_delay",), seeds=1, null_seeds=1,
                                samples_per_cycle=200)
    here = sw.run_sweep(settings)
    engine = sw.run_sweep(settings, runner=diagnosis_runner(Store(tmp_path / "store"),
                                                            workers=2))

    def plain(rows):
        return [jsonable({k: v for k, v in r.items() if k != "seconds"}) for r in rows]

    assert plain(engine.rows) == plain(here.rows)
    # the JA null names density_shape, the family's own static form (scored right:
    # sweep.FOREIGN_STATIC), since the density's folds choose their penalties without
    # a training split
    assert [r["cause"] for r in here.rows] == ["sensor_delay", "none", "sensor_delay",
                                                "density_shape"]
    assert all(r["correct"] for r in here.rows)


def test_every_study_gives_the_same_rows_through_the_engine(tmp_path: Path) -> None:
    # The stroke, scale-factor and Delta-H studies (cheap loop of tests/test_study.py) run
    # here and as run-engine tasks: the same rows but the inverse's wall-clock cost; the
    # repeated study computes nothing.
    from hystctl.experiments import study as st
    from hystctl.runs import simulate_runner
    from tests.test_study import SIM, _controller

    ctrl = _controller()
    counted: list[int] = []
    runner = simulate_runner(Store(tmp_path / "store"), progress=counted.append)
    cfg = st.StudyConfig(scale_factor=st.ScaleFactorStudy(factors=(0.9, 1.1)),
                         delta_h=st.DeltaHStudy(field_steps=(800.0,), timing_repeats=1))
    pairs = {(k, d): ctrl for k in ("h2", "hinf") for d in ("ii", "iii")}
    timing = {"inverse_us_per_sample", "inverse_us_spread", "loop_realtime_factor"}

    def plain(rows):
        return [jsonable({k: v for k, v in r.items() if k not in timing}) for r in rows]

    for run in (lambda r: st.run_stroke(cfg, SIM, pairs, r),
                lambda r: st.run_scale_factor(cfg, SIM, {"h2": ctrl}, r),
                lambda r: st.run_delta_h(cfg, SIM, ctrl, r)):
        assert plain(run(runner).rows) == plain(run(None).rows)
    records = sorted((tmp_path / "store").rglob("*.json"))
    # one PI stands for both kinds: the stroke's h2 and hinf runs are the same task
    assert len(records) == 2 * 3 + 2 + 2
    stamps = [p.stat().st_mtime_ns for p in records]
    first = len(counted)
    st.run_stroke(cfg, SIM, pairs, runner)
    assert len(counted) == first + 12  # progress counts the reused runs too
    assert [p.stat().st_mtime_ns for p in records] == stamps  # none was written again


def test_a_tracking_trace_survives_plain_json(tmp_path: Path) -> None:
    # The 50 Hz study's figures are drawn from the traces its engine runs return.
    import numpy as np

    from hystctl.simulation.closed_loop import TrackingTrace

    t = np.linspace(0.0, 1.0, 11)
    trace = TrackingTrace(t, t, t * 0.5, np.where(t > 0.9, np.nan, t * 0.5), 2.0, 1.5, 0.5,
                          False)
    back = TrackingTrace.from_dict(json.loads(json.dumps(jsonable(trace.as_dict()))))
    np.testing.assert_array_equal(back.e, trace.e)
    assert back.max_error_um == 1.5 and back.unstable is False
