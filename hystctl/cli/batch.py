"""``hystctl sweep COMMAND ...``: the Cartesian product of config values times seeds.

``hystctl sweep diagnosis`` is a preset: the diagnosis sweep (confusion matrix and null
false-positive rate of ``diagnose`` per generator, :mod:`hystctl.diagnosis.sweep`) with
its own defaults; ``hystctl diagnose-sweep`` is its old name, kept as an alias.

Every run goes through the one run engine (:mod:`hystctl.runs`): content-addressed
records under ``<out>/store``, local worker processes (``--workers``) or a Dask
distributed cluster (``--scheduler`` or ``HYSTCTL_SCHEDULER``).
"""

from __future__ import annotations

import copy
import itertools
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

from hystctl.cli.app import (
    OLD_CONFIG_HELP,
    app,
    case_name,
    config_argument,
    design_of_case,
    emit,
    obtain_controller,
    progress,
    scheduler_address,
)
from hystctl.errors import ConfigError, HystctlError
from hystctl.io.files import check_output

if TYPE_CHECKING:
    from hystctl.runs import Task

#: The batchable commands a sweep varies (``design`` is study robust's own task).
SWEEPABLE = ("simulate", "synth", "fit", "diagnose")

#: The preset of ``hystctl sweep``: the diagnosis sweep (``hystctl diagnose-sweep``).
DIAGNOSIS = "diagnosis"

#: The preset's defaults where the option is not given: seeds per effect, workers,
#: generators.
DIAGNOSIS_DEFAULTS = {"seeds": 6, "workers": 2, "generator": "both"}

#: Exit code of a sweep in which some runs failed (their errors are in the table).
EXIT_FAILED_RUNS = 4

#: The metrics each command's figure plots against every varied key.
HEADLINE = {"simulate": ("max_error_um", "rms_error_um"),
            "synth": ("gamma", "closed_loop_hinf", "S_1hz"), "fit": ("cost", "nfev"),
            "diagnose": ("gain", "extended_holdout_rmse")}

#: The axis label of each headline metric, with its unit.
METRIC_LABELS = {
    "max_error_um": "milling peak |r - y| [um]", "rms_error_um": "milling RMS error [um]",
    "gamma": "gamma, weighted closed-loop norm [-]",
    "closed_loop_hinf": "weighted closed-loop H-inf norm [-]", "S_1hz": "|S(1 Hz)| [1]",
    "cost": "fit cost, 0.5 sum of scaled residuals^2 [1]", "nfev": "model evaluations [-]",
    "gain": "held-out gain of the extension [1]",
    "extended_holdout_rmse": "extended held-out RMSE, fraction of range [1]",
}


def parse_value(text: str) -> Any:
    """A --vary value: int, float, true/false, null (YAML's; ``none`` stays a string,
    the name of the hidden effect ``none``), else the text itself."""
    low = text.strip().lower()
    if low in ("null", "~"):
        return None
    if low in ("true", "false"):
        return low == "true"
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return text.strip()


def parse_vary(items: list[str]) -> dict[str, list[Any]]:
    """``KEY=V1,V2`` options as {dotted key: [values]}; one line if malformed."""
    out: dict[str, list[Any]] = {}
    for item in items:
        key, sep, values = item.partition("=")
        if not sep or not key.strip() or not values.strip():
            raise ConfigError(f"--vary {item!r}: give KEY=V1,V2,... e.g. "
                              "--vary loop.bias_field=0,1e4")
        if key in out:
            raise ConfigError(f"--vary {key} is given twice; list all its values once")
        out[key.strip()] = [parse_value(v) for v in values.split(",")]
    return out


def _set(mapping: dict, key: str, value: Any, source: str) -> None:
    """Set the dotted ``key`` of a nested config mapping (it must exist)."""
    node = mapping
    parts = key.split(".")
    for part in parts[:-1]:
        if not isinstance(node.get(part), dict):
            raise ConfigError(f"{source}: --vary {key}: no section {part!r}; give a dotted "
                              "key of the config, e.g. loop.bias_field")
        node = node[part]
    if parts[-1] not in node:
        raise ConfigError(f"{source}: --vary {key}: unknown key {parts[-1]!r}; valid keys "
                          f"there are: {', '.join(sorted(node))}")
    node[parts[-1]] = value


def _config_class(command: str) -> type:
    if command == "simulate":
        from hystctl.experiments.simulate import SimulateConfig

        return SimulateConfig
    if command == "fit":
        from hystctl.experiments.fit import FitConfig

        return FitConfig
    if command == "diagnose":
        from hystctl.experiments.diagnose import DiagnoseConfig

        return DiagnoseConfig
    from hystctl.experiments.synth import SynthConfig

    return SynthConfig


def seed_key(command: str, base: dict[str, Any], choices: dict[str, Any]) -> str | None:
    """The config key a sweep's ``--seeds`` sets for ``command``, or None when its runs
    take no seed (synth; fit and diagnose of data files)."""
    if command == "simulate":
        return "noise.seed"
    if command == "fit" and not base.get("data"):
        return "synthetic.seed"  # a new noise draw of the synthetic set
    if command == "diagnose" and not choices.get("data"):
        return "synthetic.seed"  # a new draw of the generated set
    return None


def _get(mapping: dict, key: str) -> Any:
    for part in key.split("."):
        mapping = mapping[part]
    return mapping


def build_tasks(command: str, choices: dict[str, str], base: dict[str, Any], source: str,
                vary: dict[str, list[Any]], seeds: int,
                controller: dict | None) -> list[Task]:
    """One task per combination of the varied values and each seed; every config is
    checked here (keys, values and the resource guard), so a bad value is one line
    before any run starts.

    The seed is :func:`seed_key`'s key: ``--seeds N`` sets it to 0..N-1, unless
    ``--vary`` gives it values itself (then each value is one run, and ``--seeds`` over
    1 is refused: both would set it).  Runs that take no seed are made once.
    """
    from hystctl.io.limits import check_batch_runs
    from hystctl.runs import Task

    cls = _config_class(command)
    keys = list(vary)
    key = seed_key(command, base, choices)
    if key in vary and seeds > 1:
        raise ConfigError(f"--vary {key} and --seeds {seeds} both set the seed; give the "
                          f"seeds in --vary {key}=... alone, or drop it and use --seeds")
    own_seeds = seeds if key is not None and key not in vary else 1
    check_batch_runs(math.prod(len(v) for v in vary.values()) * float(own_seeds), source)
    checked: dict[tuple, list[Path]] = {}
    tasks = []
    for combo in itertools.product(*(vary[k] for k in keys)):
        varied = dict(zip(keys, combo, strict=True))
        for seed in range(own_seeds):
            mapping = _task_mapping(cls, base, varied, key if key not in vary else None,
                                    seed, source)
            run_seed = _get(mapping, key) if key is not None else 0
            inputs = _task_inputs(command, mapping, choices, checked)
            tasks.append(Task(command, dict(choices), mapping,
                              run_seed if isinstance(run_seed, int) else 0,
                              dict(zip(keys, combo, strict=True)), controller, inputs))
    return tasks


def _task_mapping(cls: type, base: dict[str, Any], varied: dict[str, Any],
                  seed_name: str | None, seed: int, source: str) -> dict[str, Any]:
    """The config mapping of one task: ``base`` with the ``varied`` values and, where
    ``seed_name`` is given, the seed set; checked (keys, values, the resource guard) so a
    bad value is one line naming the combination."""
    from hystctl.io.config import from_mapping
    from hystctl.io.limits import check_resources

    mapping = copy.deepcopy(base)
    for name, value in varied.items():
        _set(mapping, name, value, source)
    if seed_name is not None:
        _set(mapping, seed_name, seed, source)
    label = ", ".join(f"{k}={v}" for k, v in varied.items())
    where = f"{source} ({label or 'base'})"
    try:
        check_resources(from_mapping(cls, copy.deepcopy(mapping), where), where)
    except ConfigError:
        raise
    except HystctlError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    return mapping


def _task_inputs(command: str, mapping: dict[str, Any], choices: dict[str, Any],
                 checked: dict[tuple, list[Path]]) -> dict[str, str]:
    """The SHA-256 of the data files one task reads: a fit's (:func:`_fit_inputs`), a
    diagnosis's ``--data`` files, none for the other commands."""
    from hystctl.io.data import data_files
    from hystctl.runs import file_hashes

    if command == "fit":
        return _fit_inputs(mapping, checked)
    if command == "diagnose" and choices.get("data"):
        return file_hashes(data_files(choices["data"]))
    return {}


def _fit_inputs(mapping: dict[str, Any], checked: dict[tuple, list[Path]]) -> dict[str, str]:
    """The SHA-256 of every data file a fit task reads (its ``data`` and ``validate``),
    each data set read and checked once before any run (a bad file, or a folder link
    that leaves the folder, is one line), and only its checked files hashed."""
    from hystctl.io.data import data_files, read_dataset
    from hystctl.runs import file_hashes

    out: dict[str, str] = {}
    for key in ("data", "validate"):
        paths = tuple(str(p) for p in mapping.get(key) or ())
        if not paths:
            continue
        if paths not in checked:
            read_dataset(list(paths))
            checked[paths] = data_files(paths)
        out.update(file_hashes(checked[paths]))
    return out


def _choices(command: str, target: list[str], controller: str, case: str,
             data: list[str] | None = None, generator: str = "hem"
             ) -> tuple[dict[str, Any], Path | None]:
    """The command's choices and its config path from the positional arguments."""
    from hystctl.experiments.simulate import check_case, check_kind

    if command == "diagnose":
        if len(target) > 1:
            raise ConfigError("sweep diagnose takes [CONFIG] (its data are --data PATH ..., "
                              "else the set the config's synthetic section generates)")
        from hystctl.diagnosis.sweep import check_generator

        check_generator(generator)
        if data:
            from hystctl.io.data import read_dataset

            read_dataset(list(data))  # a bad file is one line before any run starts
            choices: dict[str, Any] = {"data": [str(p) for p in data]}
        else:
            choices = {"generator": generator}
        return choices, (Path(target[0]) if target else None)
    kind = check_kind(controller)
    if command == "simulate":
        if not target or len(target) > 2:
            raise ConfigError("sweep simulate takes CASE [CONFIG], e.g. hystctl sweep simulate "
                              "case-ii configs/simulate.yaml --vary loop.bias_field=0,1e4")
        return {"case": check_case(case_name(target[0], "sweep simulate")), "kind": kind}, (
            Path(target[1]) if len(target) == 2 else None)
    if command == "fit":
        if len(target) > 1:
            raise ConfigError("sweep fit takes [CONFIG] (its data are the config's data and "
                              "validate keys, or its synthetic set)")
        return {}, (Path(target[0]) if target else None)
    if len(target) > 1:
        raise ConfigError("sweep synth takes [CONFIG] (the kind and case are --controller and "
                          "--case)")
    return {"kind": kind, "case": design_of_case(case)}, (Path(target[0]) if target else None)


@app.command()
def sweep(
    command: str = typer.Argument(..., metavar="COMMAND",
                                  help=f"One of: {', '.join(SWEEPABLE)}; or the preset "
                                  f"{DIAGNOSIS} (the diagnosis sweep, see diagnose-sweep)."),
    target: list[str] = typer.Argument(
        None, metavar="[CASE] [CONFIG]",
        help="simulate: CASE (case-i, case-ii or case-iii), then the YAML config; synth, "
        "fit, diagnose: the YAML config.  Built-in defaults if the config is omitted."),
    vary: list[str] = typer.Option(None, "--vary", help="KEY=V1,V2,...: a dotted config key "
                                   "and its values (repeat for a Cartesian product)."),
    seeds: int | None = typer.Option(None, "--seeds", help="Seeds per combination (0..N-1; "
                                     "default 1); diagnosis: seeds per effect (default 6)."),
    workers: int | None = typer.Option(None, "--workers", help="Local worker processes "
                                       "(default 1; diagnosis: 2)."),
    scheduler: str | None = typer.Option(
        None, "--scheduler", help="Dask distributed scheduler address (default: "
        "$HYSTCTL_SCHEDULER; unset: local workers)."),
    controller: str = typer.Option("h2", "--controller", help="h2 or hinf."),
    case: str = typer.Option("case-ii", "--case", help="synth: the case whose disturbance "
                             "weight is designed for, case-ii or case-iii."),
    data: list[str] = typer.Option(None, "--data", help="diagnose: a measured data file or "
                                   "folder (repeat for several); default: the config's "
                                   "synthetic set, one draw per seed."),
    generator: str | None = typer.Option(
        None, "--generator", help="diagnose without --data: hem (default), ja "
        "(Jiles-Atherton) or bw (Bouc-Wen) generates the set; diagnosis: also both "
        "(hem and ja, the default) or all."),
    effect: list[str] = typer.Option(None, "--effect", help="diagnosis: a hidden effect to "
                                     "run (repeat; default every effect and compound)."),
    null_seeds: int = typer.Option(40, "--null-seeds", help="diagnosis: null sets."),
    samples_per_cycle: int = typer.Option(600, "--samples-per-cycle",
                                          help="diagnosis: samples per drive period."),
    effect_noise: str = typer.Option("white", "--effect-noise",
                                     help="diagnosis: noise of the effect sets, white or ar1."),
    field_noise: float = typer.Option(0.0, "--field-noise",
                                      help="diagnosis: white noise on the field channel of "
                                           "every set, a fraction of its range (0.005: 0.5 %)."),
    out: Path | None = typer.Option(None, "--out", help="Output folder (default "
                                    "results/sweep-<command>): sweep.h5, figures, store/."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON summary."),
) -> None:
    """Run COMMAND over the Cartesian product of --vary values times --seeds."""
    if command == DIAGNOSIS:
        given = {"seeds": seeds, "workers": workers, "generator": generator}
        opts = {k: DIAGNOSIS_DEFAULTS[k] if v is None else v for k, v in given.items()}
        if len(target or []) > 1 or vary:
            raise ConfigError("sweep diagnosis takes [CONFIG] and no --vary")
        diagnosis_sweep(Path(target[0]) if target else None, opts["generator"], effect,
                        opts["seeds"], null_seeds, opts["workers"], scheduler,
                        samples_per_cycle, effect_noise,
                        (out or Path(f"results/sweep-{DIAGNOSIS}")) / "diagnose-sweep.h5",
                        as_json, field_noise)
        return
    seeds, workers = (1 if seeds is None else seeds), (1 if workers is None else workers)
    _command_sweep(command, list(target or []), vary or [], seeds, workers, scheduler,
                   controller, case, data, generator or "hem", out, as_json)


def _command_sweep(command: str, target: list[str], vary: list[str], seeds: int,
                   workers: int, scheduler: str | None, controller: str, case: str,
                   data: list[str] | None, generator: str, out: Path | None,
                   as_json: bool) -> None:
    """``hystctl sweep COMMAND``: every run of the product through the run engine."""
    from hystctl.io.config import load_config, to_mapping
    from hystctl.runs import Store, controller_record, run_batch
    from hystctl.runs.workers import stop_on_signals

    if command not in SWEEPABLE:
        raise ConfigError(f"sweep: command {command!r} is not batchable; use one of "
                          f"{', '.join(SWEEPABLE)}")
    if seeds < 1 or workers < 1:
        raise ConfigError("--seeds and --workers must be >= 1")
    from hystctl.io.limits import check_batch_runs

    varied = parse_vary(vary)
    check_batch_runs(math.prod(len(v) for v in varied.values()) * float(seeds), "sweep")
    choices, config = _choices(command, target, controller, case, data, generator)
    scheduler = scheduler_address(scheduler)
    out = out or Path(f"results/sweep-{command}")
    check_output(out / "sweep.h5")
    cls = _config_class(command)
    base_cfg = load_config(cls, config)
    source = str(config) if config else "<defaults>"
    record = None
    if command == "simulate":
        from hystctl.experiments.simulate import DESIGN_FOR_CASE

        ctrl, _ = obtain_controller(base_cfg, choices["kind"], DESIGN_FOR_CASE[choices["case"]],
                                    None)
        record = controller_record(ctrl)
    base = to_mapping(base_cfg)
    tasks = build_tasks(command, choices, base, source, varied, seeds, record)
    if seeds > 1 and seed_key(command, base, choices) is None:
        sys.stderr.write(f"hystctl: note: sweep {command} runs take no seed (its data are "
                         f"files or it draws nothing): --seeds {seeds} computes each run "
                         "once\n")
    # SIGTERM / SIGHUP from here to the written result stop the command cleanly (exit
    # 128 + N, what was kept said), the batch's runs and the writing of its result alike
    with stop_on_signals():
        with progress(f"sweep {command}", len(tasks)) as advance:
            outcome = run_batch(tasks, Store(out / "store"), workers=workers,
                                scheduler=scheduler, numba_cache=str(out / "numba-cache"),
                                progress=advance)
        runs = [_run_row(t, r) for t, r in zip(tasks, outcome.records, strict=True)]
        written = _write(out, command, choices, runs, {"vary": vary, "seeds": seeds,
                                                       "base": base})
        figures = _figures(out, command, runs, list(varied))
    summary = {"command": command, **choices, "runs": runs, "failed": outcome.failed,
               "computed": outcome.computed, "reused": outcome.reused, "out": str(written),
               "figures": [str(f) for f in figures],
               "executor": f"dask {scheduler}" if scheduler else f"{workers} local worker(s)"}
    emit(summary, as_json, f"sweep {command}: {len(runs)} runs ({outcome.computed} computed, "
         f"{outcome.reused} reused, {outcome.failed} failed) -> {written}")
    if outcome.failed:
        raise typer.Exit(EXIT_FAILED_RUNS)


def _run_row(task: Task, record: dict[str, Any]) -> dict[str, Any]:
    """One run of the JSON and of the table: varied values, seed, status, summary keys."""
    from hystctl.runs import DONE

    row: dict[str, Any] = {**task.values, "seed": task.seed, "status": record["status"],
                           "key": task.key}
    if record["status"] == DONE:
        row.update(record["summary"])
    else:
        row["error"] = record.get("error", "")
    return row


def _scalar_rows(runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if v is None or isinstance(v, (bool, int, float, str))}
            for r in runs]


def _write(out: Path, command: str, choices: dict[str, str], runs: list[dict[str, Any]],
           config: dict[str, Any]) -> Path:
    """``<out>/sweep.h5``: one table row per run (varied values, seed, metrics, status)."""
    from hystctl.io.hdf5 import write_result
    from hystctl.results.table import rows_tree
    from hystctl.runs import DONE

    tree = {"@attrs": {"sweep_command": command, **choices, "runs": len(runs),
                       "failed": sum(r["status"] != DONE for r in runs)},
            "rows": rows_tree(_scalar_rows(runs))}
    return write_result(out / "sweep.h5", tree, config, None, f"sweep {command}")


def _figures(out: Path, command: str, runs: list[dict[str, Any]], keys: list[str]) -> list[Path]:
    """One PNG per varied key: each headline metric against it (seeds as points)."""
    from hystctl.config_reference import key_unit
    from hystctl.figures.simulation import sweep_figure
    from hystctl.runs import DONE

    figures = []
    for key in keys:
        points = [(r[key], {m: r.get(m) for m in HEADLINE[command]}) for r in runs
                  if r["status"] == DONE and isinstance(r.get(key), (int, float))
                  and not isinstance(r.get(key), bool)]
        if not points:
            continue
        metrics = {m: [(x, v[m]) for x, v in points
                       if isinstance(v[m], (int, float)) and math.isfinite(v[m])]
                   for m in HEADLINE[command]}
        unit = key_unit(_config_class(command), key)
        label = f"{key} [{unit}]" if unit else f"{key} (no unit documented)"
        figures.append(sweep_figure(
            metrics, label, out / f"sweep-{key.replace('.', '_')}.png",
            f"sweep {command}: metrics against {key}, {len(points)} runs",
            {m: METRIC_LABELS.get(m, m) for m in metrics}))
    return figures


@app.command("diagnose-sweep")
def diagnose_sweep(
    config: Path | None = typer.Argument(
        None, metavar="CONFIG", help="YAML config (configs/diagnose.yaml); its diagnose "
        "section is used; built-in defaults if omitted."),
    generator: str = typer.Option("both", "--generator",
                                  help="hem (the model diagnose fits), ja (Jiles-Atherton), "
                                       "bw (Bouc-Wen), both (hem and ja) or all."),
    effect: list[str] = typer.Option(None, "--effect",
                                     help="Hidden effect to run (repeat the flag for several; "
                                          "default: every catalogued effect and the "
                                          "compounds rate_dependence+sensor_delay and "
                                          "rate_dependence+sensor_offset)."),
    seeds: int = typer.Option(6, "--seeds", help="Seeds per catalogued effect (1000..)."),
    null_seeds: int = typer.Option(40, "--null-seeds",
                                   help="Null sets (2000..; AR(1) and white noise alternate)."),
    jobs: int = typer.Option(2, "--jobs", "--workers",
                             help="Local worker processes (one BLAS thread each; 1: in this "
                                  "process)."),
    scheduler: str | None = typer.Option(
        None, "--scheduler", help="Dask distributed scheduler address (default "
        "$HYSTCTL_SCHEDULER; unset: local workers)."),
    samples_per_cycle: int = typer.Option(600, "--samples-per-cycle",
                                          help="Samples per drive period."),
    effect_noise: str = typer.Option("white", "--effect-noise",
                                     help="Noise of the effect sets: white or ar1."),
    field_noise: float = typer.Option(0.0, "--field-noise",
                                      help="White noise on the field channel of every set, "
                                           "a fraction of its range (0.005: 0.5 %)."),
    config_option: Path | None = typer.Option(None, "--config", hidden=True,
                                              help=OLD_CONFIG_HELP),
    out: Path = typer.Option(Path("results/diagnose-sweep.h5"), "--out",
                             help="HDF5 result path."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON summary."),
) -> None:
    """Diagnose generated sets with each effect hidden and null sets; score per generator.

    The old name of ``hystctl sweep diagnosis`` (here OUT is the HDF5 file)."""
    diagnosis_sweep(config_argument(config, config_option, "hystctl diagnose-sweep CONFIG"),
                    generator, effect, seeds, null_seeds, jobs, scheduler, samples_per_cycle,
                    effect_noise, out, as_json, field_noise)


def diagnosis_sweep(config_path: Path | None, generator: str, effect: list[str] | None,
                    seeds: int, null_seeds: int, jobs: int, scheduler: str | None,
                    samples_per_cycle: int, effect_noise: str, out: Path,
                    as_json: bool, field_noise: float = 0.0) -> None:
    """The preset: every generated set a content-addressed run of the run engine (its
    store beside ``out``), scored per generator; the result written to ``out``."""
    from hystctl.diagnosis.sweep import HIDDEN, SweepSettings, generator_set
    from hystctl.experiments.diagnose import DiagnoseConfig
    from hystctl.experiments.sweep import SweepConfig, markdown, run
    from hystctl.io.config import load_config
    from hystctl.io.limits import MAX_SAMPLES_PER_CYCLE, check_batch_runs, check_count
    from hystctl.results import sweep as sweep_result
    from hystctl.runs import Store, engine_runner

    check_output(out)
    check_count(samples_per_cycle, MAX_SAMPLES_PER_CYCLE, "--samples-per-cycle",
                "samples per drive period", "diagnose-sweep", "give fewer, e.g. 600")
    settings = SweepSettings(generators=generator_set(generator),
                             effects=tuple(effect) if effect else HIDDEN, seeds=seeds,
                             null_seeds=null_seeds, jobs=jobs,
                             samples_per_cycle=samples_per_cycle, effect_noise=effect_noise,
                             field_noise=field_noise)
    check_batch_runs(settings.runs(), "diagnose-sweep", "--seeds / --null-seeds")
    config = SweepConfig(settings, load_config(DiagnoseConfig, config_path).diagnose)
    scheduler = scheduler_address(scheduler)
    # every set is a content-addressed run of the run engine, beside the result
    runner = engine_runner(Store(out.parent / "store"), workers=jobs, scheduler=scheduler,
                              numba_cache=str(out.parent / "numba-cache"))
    with progress("diagnose-sweep", total=settings.runs()) as advance:
        result = run(config, advance, runner)
    sweep_result.write(out, result, config)
    summary = {**result.summary(), "out": str(out),
               "rows": [{k: v for k, v in r.items() if k != "candidates"}
                        for r in result.rows]}
    verdict = "all criteria met" if result.passed else "criteria NOT all met"
    text = (markdown(result.summary()) + f"\n{len(result.rows)} sets in "
            f"{result.seconds:.0f} s; {verdict}; wrote {out}")
    emit(summary, as_json, text)
