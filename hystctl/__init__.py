"""hystctl: batch experiment runner for hysteretic smart-material actuators.

The method follows R.C. Smith and J. Nealis, "Model-based robust control design
for magnetostrictive transducers operating in hysteretic and nonlinear regimes"
(the paper in ``shared/paper/``).  Layers:

* pure numerics: :mod:`hystctl.models`, :mod:`hystctl.inverse`,
  :mod:`hystctl.fitting`, :mod:`hystctl.transducer`, :mod:`hystctl.control`,
  :mod:`hystctl.simulation`, :mod:`hystctl.diagnosis`;
* orchestration (one run of one experiment): :mod:`hystctl.experiments`;
* edges: :mod:`hystctl.io` (config, data files, HDF5), :mod:`hystctl.figures`,
  :mod:`hystctl.cli`.

The public API is the names of ``__all__``, importable from ``hystctl`` itself: the
model (14) and its two inverses, the configs, fit, invert, synthesize, simulate,
diagnose, and the readers of data files and results.  Each CLI command is one of
these ``run_*`` functions between loading its config and writing its result, so a
notebook that calls them gets the command's numbers.  A name is imported on first
use (PEP 562), so ``import hystctl`` loads no numerics; ``docs/python.md`` walks the
paper's case ii.

Examples
--------
>>> import hystctl
>>> "run_checked_simulation" in hystctl.__all__
True
>>> model = hystctl.HomogenizedEnergyModel(hystctl.parameter_set("terfenol-d"))
>>> bool(model.magnetization([0.0, 4.0e4])[-1] > 0.0)
True

``diagnose`` (:func:`hystctl.diagnosis.engine.diagnose`) is public as
:func:`run_diagnose`, the same call; its example is there.
"""

import importlib as _importlib

__version__ = "0.1.0"

#: Each public name -> ``module`` (where it is defined under that name) or
#: ``module:name`` (the readers: every result module calls its reader ``read``).
#: Imported by :func:`__getattr__` on first use; no import statement names these
#: modules, so importing ``hystctl`` stays light and ties no module to the package.
_API: dict[str, str] = {
    # the model (14) of Section 2.1
    "HEMParameters": "hystctl.models.parameters",
    "QuadratureSettings": "hystctl.models.parameters",
    "TERFENOL_D": "hystctl.models.parameters",
    "parameter_set": "hystctl.models.parameters",
    "HomogenizedEnergyModel": "hystctl.models.hem",
    # its inverses (Section 2.2)
    "Algorithm1Inverse": "hystctl.inverse",
    "ExactInverse": "hystctl.inverse",
    # the transducer (21) and a controller K
    "TransducerParameters": "hystctl.transducer",
    "Controller": "hystctl.control.controller",
    # configs: one frozen dataclass per command, read from YAML
    "load_config": "hystctl.io.config",
    "FitConfig": "hystctl.experiments.fit",
    "InvertConfig": "hystctl.experiments.invert",
    "SynthConfig": "hystctl.experiments.synth",
    "SimulateConfig": "hystctl.experiments.simulate",
    "DiagnoseConfig": "hystctl.experiments.diagnose",
    "DiagnosisSettings": "hystctl.diagnosis.engine",
    # measured data
    "Experiment": "hystctl.measurements",
    "read_experiment": "hystctl.io.data.datafile",
    "read_dataset": "hystctl.io.data.dataset",
    # one run of each experiment (what each command computes)
    "synthetic_experiments": "hystctl.experiments.fit",
    "run_fit": "hystctl.experiments.fit",
    "run_invert": "hystctl.experiments.invert",
    "run_synth": "hystctl.experiments.synth",
    "run_simulation": "hystctl.experiments.simulate",
    "run_checked_simulation": "hystctl.experiments.simulate",
    "run_diagnose": "hystctl.experiments.diagnose",
    "synthetic_dataset": "hystctl.experiments.diagnose",
    # result readers
    "read_model": "hystctl.results.models",
    "read_fit": "hystctl.results.fit:read",
    "read_invert": "hystctl.results.invert:read",
    "read_synth": "hystctl.results.synth:read",
    "read_controller": "hystctl.io.controller",
    "read_simulation": "hystctl.results.simulate:read",
    "read_closed_loop_result": "hystctl.results.simulate",
    "read_study": "hystctl.results.study:read",
    "read_diagnosis": "hystctl.results.diagnose:read",
    # BLAS / OpenMP threads, as a command pins them (--threads N)
    "pinned_threads": "hystctl.runtime",
}

__all__ = list(_API)


def __getattr__(name: str) -> object:
    """The public object ``name``, imported from its module on first use (PEP 562)."""
    target = _API.get(name)
    if target is None:
        raise AttributeError(f"module 'hystctl' has no attribute {name!r}; the public API "
                             "is hystctl.__all__")
    module, _, attr = target.partition(":")
    value = getattr(_importlib.import_module(module), attr or name)
    globals()[name] = value  # later reads skip this function
    return value


def __dir__() -> list[str]:
    return sorted({*(n for n in globals() if not n.startswith("_")), *__all__,
                   "__version__"})
