"""The Typer application and what every command shares.

Commands are thin: parse options, load the config, call one orchestration
function, write the result, print a summary (or ``--json``), exit.
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import functools
import importlib
import json
import os
import sys
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer
from typer.core import TyperArgument, TyperCommand

from hystctl import __version__
from hystctl.errors import ConfigError, HystctlError, value_repr
from hystctl.runtime import pinned_threads, requested_threads

if TYPE_CHECKING:
    from hystctl.control.controller import Controller
    from hystctl.experiments.simulate import SimulateConfig
    from hystctl.results.models import LoadedModel


#: The BLAS/OpenMP thread count of this invocation (``--threads``, set by
#: :func:`hystctl.cli.main`); None: ``HYSTCTL_THREADS`` or 1.
THREADS: contextvars.ContextVar[int | None] = contextvars.ContextVar("hystctl_threads",
                                                                    default=None)

#: The options every command takes anywhere on its command line, and the exit codes:
#: the epilog of ``hystctl --help`` (:data:`COMMAND_EPILOG`: of every command's).
GLOBAL_HELP = (
    "Global options, anywhere on the command line: --debug (the traceback of an error), "
    "--threads N (BLAS/OpenMP threads for the whole command, and the threads a fit spreads "
    "its independent model runs over: the same digits, less wall time; default "
    "HYSTCTL_THREADS or 1). "
    "Every command takes --json (one JSON summary on stdout); hystctl --version prints the "
    "version.\n\n"
    "Exit codes: 0 success; 2 bad input or a run that cannot be done (one line on stderr); "
    "3 simulate: the closed loop went unstable (its result is written, flagged); "
    "4 sweep: some runs failed (each recorded with its error); 128+N stopped by signal N "
    "(130: Ctrl-C, 143: SIGTERM); 1 an internal error (rerun with --debug)."
)

#: The short form of :data:`GLOBAL_HELP`, under every command's ``--help``.
COMMAND_EPILOG = (
    "Anywhere on the command line: --debug (the traceback of an error), --threads N "
    "(BLAS/OpenMP threads; default HYSTCTL_THREADS or 1).  Exit codes: 0 success, 2 bad "
    "input, 3 the loop went unstable (simulate), 4 some runs failed (sweep), 128+N stopped "
    "by signal N; hystctl --help says more."
)


def usage_name(argument: TyperArgument) -> str:
    """An argument on the usage line: ``CASE`` (required), ``[CONFIG]`` (optional),
    ``DATA...`` (several); a metavar already in brackets, or of several words
    (``DATA... [CONFIG]``), is kept as it is."""
    name = argument.metavar or argument.name.upper()
    if not argument.required and not name.startswith("["):
        name = f"[{name}]"
    if argument.nargs != 1 and "..." not in name and " " not in name:
        name += "..."
    return name


class Command(TyperCommand):
    """A command whose usage line reads ``hystctl simulate [OPTIONS] CASE [CONFIG]``."""

    def collect_usage_pieces(self, ctx: Any) -> list[str]:
        pieces = [self.options_metavar] if self.options_metavar else []
        for param in self.get_params(ctx):
            if isinstance(param, TyperArgument):
                pieces += [] if param.hidden else [usage_name(param)]
            else:
                pieces += param.get_usage_pieces(ctx)
        return pieces


class _App(typer.Typer):
    """``typer.Typer`` whose commands run with pinned threads (:mod:`hystctl.runtime`)
    and under :func:`numerics_warnings`, with :class:`Command`'s usage line and the
    global options in their help."""

    def command(self, *args: Any, **kwargs: Any) -> Callable[[Callable], Callable]:
        kwargs.setdefault("cls", Command)
        kwargs.setdefault("epilog", COMMAND_EPILOG)
        register = super().command(*args, **kwargs)

        def decorator(func: Callable) -> Callable:
            @functools.wraps(func)
            def run(**params: Any) -> Any:
                # pinned here, not around the parsing: a --help loads no BLAS
                threads = THREADS.get()
                with pinned_threads(requested_threads() if threads is None else threads), \
                        numerics_warnings(params):
                    return func(**params)

            register(run)
            return func

        return decorator


def _inputs(params: dict[str, Any]) -> str:
    """The files and folders a command was given (its Path and list arguments, not --out)."""
    named: list[str] = []
    for key, value in params.items():
        if key == "out" or value is None:
            continue
        values = value if isinstance(value, (list, tuple)) else [value]
        named += [str(v) for v in values if isinstance(v, Path) or (
            isinstance(value, (list, tuple)) and isinstance(v, str))]
    return ", ".join(named) or "the built-in config"


def _out_of_range(params: dict[str, Any], what: str) -> ConfigError:
    return ConfigError(f"{_inputs(params)}: a value is out of range for the numerics ({what}); "
                       "check the magnitudes and units of the config and data")


@contextlib.contextmanager
def numerics_warnings(params: dict[str, Any]) -> Iterator[None]:
    """Run a command, holding back the warnings its numerics raise.

    When the command fails with a one-line error (or with an internal error after a
    warning, which means a value drove the numerics out of range), the warnings are
    dropped and the one line names them and the command's input files.  A warning that
    a filter turns into an exception (``python -W error``, the test suite) becomes such
    a line too.  When the command succeeds, the warnings it recorded (the filters in
    force decide which: a repeated one is recorded once) are re-issued unchanged.
    """
    with warnings.catch_warnings(record=True) as caught:  # the filters in force still apply
        try:
            yield
        except Warning as exc:  # a warning that a filter (python -W error) turned into an error
            raise _out_of_range(params, f"{type(exc).__name__}: {value_repr(str(exc))}") \
                from None
        except HystctlError as exc:
            if not caught:
                raise
            raise type(exc)(f"{exc} (after {_warned(caught)}; check the values in "
                            f"{_inputs(params)})") from None
        except (ArithmeticError, ValueError) as exc:  # numpy's LinAlgError is a ValueError
            if not caught:
                raise
            raise _out_of_range(params, f"{_warned(caught)}, then {type(exc).__name__}") \
                from None
    for w in caught:
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)


def _warned(caught: list[warnings.WarningMessage]) -> str:
    first = caught[0]
    where = Path(first.filename).stem
    return (f"{len(caught)} numerical warning(s), first {first.category.__name__}: "
            f"{value_repr(str(first.message))} in {where}")


app = _App(
    add_completion=False,
    no_args_is_help=True,
    help=(
        "Batch experiment runner for hysteretic smart-material actuators: fit the "
        "homogenized energy model, build inverse compensators, synthesize H2 / "
        "H-infinity controllers, simulate the milling loop, diagnose model discrepancy. "
        "Every command reads a YAML config, given as its last argument [CONFIG] (built-in "
        "defaults if omitted); cases are spelled case-i, case-ii, case-iii."
    ),
    epilog=GLOBAL_HELP,
)


def _print_version(value: bool) -> None:
    if value:
        sys.stdout.write(f"hystctl {__version__}\n")
        raise typer.Exit(0)


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", is_eager=True, callback=_print_version,
                                 help="Print the package version and exit."),
) -> None:
    """hystctl: hysteretic actuator experiments from YAML configs."""


def deferred(module: str, name: str | None = None) -> Any:
    """``module`` (or its function ``name``), imported when first used.

    A command module is imported for every ``--help``; what it runs (the numerics,
    HDF5, figures) is imported only when the command runs.  The stand-in of a function
    looks the function up at each call, and the stand-in of a module reads and sets
    the module's own attributes, so a test may replace either.
    """
    if name is None:
        return _DeferredModule(module)

    def call(*args: Any, **kwargs: Any) -> Any:
        return getattr(importlib.import_module(module), name)(*args, **kwargs)

    call.__name__ = call.__qualname__ = name
    call.__doc__ = f"``{module}.{name}``, imported on the first call."
    return call


class _DeferredModule:
    """A module imported on its first attribute read or write (:func:`deferred`); its
    ``__dict__`` is the module's, so that it reads and writes as the module itself."""

    __slots__ = ("_module_name",)

    def __init__(self, name: str) -> None:
        object.__setattr__(self, "_module_name", name)

    @property
    def __dict__(self) -> dict[str, Any]:  # type: ignore[override]
        return importlib.import_module(self._module_name).__dict__

    def __getattr__(self, attr: str) -> Any:
        return getattr(importlib.import_module(self._module_name), attr)

    def __setattr__(self, attr: str, value: Any) -> None:
        setattr(importlib.import_module(self._module_name), attr, value)

    def __delattr__(self, attr: str) -> None:
        delattr(importlib.import_module(self._module_name), attr)


def deprecated(old: str, new: str) -> None:
    """One line on stderr: ``old`` still works but is spelled ``new`` now."""
    sys.stderr.write(f"hystctl: note: {old} is deprecated; write {new}\n")


#: The roman numeral of each case of Section 4, as the old ``synth --case`` spelled it.
_BARE_CASES = ("i", "ii", "iii")


def warn(line: str) -> None:
    """One line on stderr: what a run that was still done should not be trusted for."""
    sys.stderr.write(f"hystctl: warning: {line}\n")


def case_name(value: str, where: str) -> str:
    """The one spelling of a Section 4 case: ``case-i``, ``case-ii`` or ``case-iii``.

    The bare numeral (``ii``, which ``synth --case`` took) is accepted with a one-line
    deprecation note; anything else is returned unchanged for the caller to check.
    """
    if value in _BARE_CASES:
        deprecated(f"{where} {value}", f"{where} case-{value}")
        return f"case-{value}"
    return value


def design_of_case(value: str, where: str = "--case") -> str:
    """The weights ``synth`` designs for ``--case``: ``ii`` (case-ii) or ``iii``
    (case-iii); case-i runs the case-ii design (Section 4), so it has none of its own."""
    case = case_name(value, where)
    if case not in ("case-ii", "case-iii"):
        raise ConfigError(f"{where} {value!r}: use case-ii or case-iii (case-i runs the "
                          "case-ii design)")
    return case.removeprefix("case-")


#: The old ``--config FILE`` of the diagnose commands (hidden): still read, with a note.
OLD_CONFIG_HELP = "Deprecated: give the config as the last argument."


def config_argument(positional: Path | None, option: Path | None, usage: str) -> Path | None:
    """The config of a command that also took the old ``--config FILE``: the positional
    one, or the option's with a deprecation note; both at once is refused."""
    if option is None:
        return positional
    if positional is not None:
        raise ConfigError(f"two configs: {positional} and --config {option}; give one, as "
                          f"the last argument: {usage}")
    deprecated(f"--config {option}", f"the config as the last argument: {usage}")
    return option


def emit(summary: dict[str, Any], as_json: bool, text: str) -> None:
    """Print one JSON object (``--json``) or the human-readable ``text`` to stdout."""
    from hystctl.plaindata import jsonable

    if as_json:
        sys.stdout.write(json.dumps(jsonable(summary), indent=2, sort_keys=False) + "\n")
    else:
        sys.stdout.write(text.rstrip() + "\n")


def scheduler_address(option: str | None) -> str | None:
    """The Dask scheduler of ``--scheduler`` (else ``HYSTCTL_SCHEDULER``; None: local
    workers), parsed and contacted before any run starts: a bad form, a closed port or
    a peer that is not a Dask scheduler is one line in a few seconds
    (:func:`hystctl.io.scheduler.check_scheduler`)."""
    from hystctl.io.scheduler import check_scheduler

    if option:
        return check_scheduler(option, "--scheduler")
    env = os.environ.get("HYSTCTL_SCHEDULER")
    return check_scheduler(env, "HYSTCTL_SCHEDULER") if env else None


def show_progress() -> bool:
    """Progress bars only on an interactive terminal, never in CI."""
    return sys.stderr.isatty() and not os.environ.get("CI")


@contextlib.contextmanager
def progress(description: str, total: int) -> Iterator[Callable[[int], None]]:
    """Context manager yielding ``advance(n)``; a rich bar on a TTY, silent otherwise."""
    if not show_progress():
        yield lambda n=1: None
        return
    from rich.progress import Progress

    with Progress(transient=True) as bar:
        task = bar.add_task(description, total=total)
        yield lambda n=1: bar.advance(task, n)


# -- controllers, shared by ``simulate`` and ``study`` -----------------------------------
def controller_path(results_dir: Path, kind: str, design: str) -> Path:
    """Where ``make synth`` writes the controller of ``kind`` for the ``design`` weights."""
    return Path(results_dir) / f"synth-{kind}-{design}.h5"


def with_results_dir(cfg: SimulateConfig, folder: Path | None) -> SimulateConfig:
    """``cfg`` with ``controllers.results_dir`` replaced by ``folder`` (if given)."""
    if folder is None:
        return cfg
    return dataclasses.replace(
        cfg, controllers=dataclasses.replace(cfg.controllers, results_dir=str(folder)))


def obtain_controller(cfg: SimulateConfig, kind: str, design: str,
                      controller_file: Path | None) -> tuple[Controller, str]:
    """Read the synthesized controller, or synthesize it when no result file exists.

    Returns the controller and a description of where it came from.  A file whose
    stored kind is not ``kind`` is refused (ConfigError), so a run is never mislabelled.
    """
    from hystctl.io.controller import read_controller

    path = controller_file or controller_path(Path(cfg.controllers.results_dir), kind, design)
    if path.exists() or controller_file is not None:
        ctrl = read_controller(path)
        if ctrl.kind != kind:
            option = "--controller-file" if controller_file is not None else "controllers"
            raise ConfigError(
                f"{path}: holds a {ctrl.kind} controller but --controller {kind} was asked "
                f"for; pass --controller {ctrl.kind} or a {kind} file ({option})")
        return ctrl, str(path)
    return synthesize_controller(Path(cfg.controllers.synth_config), kind, design,
                                 cfg.loop.control_rate)


def controller_design(controller_file: Path | None, default: str) -> str:
    """The W_d design (``ii`` or ``iii``) of ``--controller-file``, as its synth result
    records it (root attribute ``case``); ``default`` without the option, or for a file
    that does not say."""
    if controller_file is None:
        return default
    from hystctl.io.hdf5 import ATTRS, read_attrs

    design = read_attrs(controller_file)[ATTRS].get("case")
    return design if design in ("ii", "iii") else default


def synthesize_controller(synth_config: Path, kind: str, design: str,
                          control_rate: float | None = None) -> tuple[Controller, str]:
    """Run the synthesis orchestration (``hystctl synth``) for ``kind`` and ``design``.

    Uses ``synth_config`` when it exists, else the synthesis defaults; with
    ``control_rate`` (the loop's), the design is checked sampled at that rate
    (``analysis.sample_rate``).
    """
    import dataclasses

    from hystctl.experiments.synth import SynthConfig, run_synth
    from hystctl.io.config import load_config

    path = synth_config if synth_config.exists() else None
    config = load_config(SynthConfig, path)
    if control_rate is not None:
        config = dataclasses.replace(config, analysis=dataclasses.replace(
            config.analysis, sample_rate=float(control_rate)))
    result = run_synth(config, kind, design, source=path)
    where = str(synth_config) if path else "built-in synth defaults"
    return result.synthesis.controller, f"synthesized in-process ({kind}, case {design}, {where})"


#: ``--model REF`` of the commands that take a material.
MODEL_HELP = ("The rod's model: a 'hystctl fit' result, a 'hystctl diagnose' result "
              "(PATH: the accepted model, PATH#base: the base fit) or a named set "
              "(terfenol-d); replaces the config's material and dynamic_loss.  The result "
              "records the file and its SHA-256.")


#: ``--inverse-model REF`` of the closed-loop commands.
INVERSE_MODEL_HELP = ("The model the inverse filter (and kappa) is built from, as for "
                      "--model, instead of the rod's: plant and inverse differ on purpose.")


def fitted_model(reference: Path | None, command: str) -> LoadedModel | None:
    """The model of ``--model REF`` (None without the option); one line if bad."""
    if reference is None:
        return None
    from hystctl.results.models import read_model  # the diagnosis catalogue: ~1 s

    return read_model(reference, command)


def resolve_models(cfg: SimulateConfig, model: Path | None, inverse_model: Path | None,
                   references: dict[str, LoadedModel] | None = None,
                   command: str = "simulate") -> tuple[SimulateConfig, dict[str, LoadedModel]]:
    """``cfg`` with the rod from ``--model`` and the inverse from ``--inverse-model``, and
    every model file used, by config section (``material``, ``inverse_material``).

    ``references`` are the models the config itself named (``material: {from: ...}``,
    already in ``cfg``); an option replaces the config's model.  Without an inverse
    model the inverse is the config's ``inverse_material``, or the rod's model.
    """
    used = dict(references or {})
    rod = fitted_model(model, command)
    if rod is not None:
        cfg = dataclasses.replace(cfg, material=rod.params, dynamic_loss=rod.dynamic_loss)
        used["material"] = rod
    inverse = fitted_model(inverse_model, command)
    if inverse is not None:
        cfg = dataclasses.replace(cfg, inverse_material=inverse.params,
                                  inverse_dynamic_loss=inverse.dynamic_loss)
        used["inverse_material"] = inverse
    return cfg, used


def model_provenance(used: dict[str, LoadedModel]) -> dict[str, str]:
    """The provenance attributes of the models :func:`resolve_models` used (``model_*``
    and ``inverse_model_*``)."""
    attrs: dict[str, str] = {}
    for section, loaded in used.items():
        attrs.update(loaded.provenance("model" if section == "material" else "inverse_model"))
    return attrs


def with_models(cfg: SimulateConfig, model: Path | None, inverse_model: Path | None,
                references: dict[str, LoadedModel] | None = None, command: str = "simulate"
                ) -> tuple[SimulateConfig, dict[str, str]]:
    """:func:`resolve_models`, with the provenance attributes of every model file used
    (:func:`model_provenance`) instead of the models."""
    cfg, used = resolve_models(cfg, model, inverse_model, references, command)
    return cfg, model_provenance(used)
