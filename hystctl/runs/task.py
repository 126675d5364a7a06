"""One run of a batch: the :class:`Task`, its content-addressed key, and
:func:`execute`, a pure function of the task that returns the command's JSON summary."""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import traceback
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hystctl import __version__
from hystctl.plaindata import jsonable
from hystctl.runtime import failure

#: Commands a batch can run, and the positional choices each takes.  ``design`` is one
#: candidate of ``study robust``: synthesize from a synth config, run cases i and ii
#: nominally and the mismatch draws of a study config (its config maps ``synth``,
#: ``simulate`` and ``mismatch`` to their mappings).
BATCHABLE = {"simulate": ("case", "kind"), "synth": ("kind", "case"), "fit": (),
             "diagnose": ("generator",), "design": ("kind", "structure")}


DONE, FAILED = "done", "failed"


#: Summary keys that measure the machine, not the run (wall-clock ratios): the only
#: values two executors may disagree on.
TIMING_KEYS = frozenset({"realtime_factor", "seconds", "wall_s", "inverse_us_per_sample",
                         "inverse_us_spread"})


def results_of(summary: dict[str, Any]) -> dict[str, Any]:
    """``summary`` without :data:`TIMING_KEYS`: what must be the same on every executor."""
    return {k: v for k, v in summary.items() if k not in TIMING_KEYS}


@dataclass(frozen=True)
class Task:
    """One run of a batch.

    Attributes
    ----------
    command : str
        A key of :data:`BATCHABLE` [-].
    choices : dict
        The command's positional choices (``case``, ``kind``) [-].
    config : dict
        The command's full config as a plain mapping (SI) [-].
    seed : int
        The run's seed (``simulate``: ``noise.seed``) [-].
    values : dict
        The varied config values this run has (dotted key -> value), for the table [-].
    controller : dict or None
        ``simulate``: the controller's matrices and design data [-].
    inputs : dict
        ``fit``: each data file it reads -> the SHA-256 of its bytes, so a changed file
        is a new run [-].
    """

    command: str
    choices: dict
    config: dict
    seed: int
    values: dict = field(default_factory=dict)
    controller: dict | None = None
    inputs: dict = field(default_factory=dict)

    def identity(self) -> dict[str, Any]:
        """What the run's result depends on (the varied values are part of ``config``;
        ``inputs`` are the SHA-256 of the data files a ``fit`` reads)."""
        return {"command": self.command, "choices": self.choices, "config": self.config,
                "seed": self.seed, "controller": self.controller, "inputs": self.inputs,
                "version": __version__, "source": package_digest()}

    @functools.cached_property
    def key(self) -> str:
        """SHA-256 of the canonical JSON of :meth:`identity` [-]; computed once per task
        (it travels with the task to the worker)."""
        text = json.dumps(self.identity(), sort_keys=True, default=_json_default)
        return hashlib.sha256(text.encode()).hexdigest()


@functools.lru_cache(maxsize=1)
def package_digest() -> str:
    """SHA-256 of the package's own source (every ``hystctl/**/*.py``, by relative path).

    Part of every task key beside the version, so a record computed by other code (an
    edited checkout at the same version) is never reused [-].
    """
    package = Path(__file__).resolve().parents[1]  # hystctl/ (this is hystctl/runs/)
    digest = hashlib.sha256()
    for path in sorted(package.rglob("*.py")):
        digest.update(path.relative_to(package).as_posix().encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON-serializable: {type(value).__name__}")


def controller_record(controller: Any) -> dict[str, Any]:
    """A :class:`~hystctl.control.controller.Controller` as plain data (for a task)."""
    ff = controller.feedforward
    A, B, C, D = controller.joint()  # 2dof: the two-input K
    return {"A": np.asarray(A).tolist(), "B": np.asarray(B).tolist(),
            "C": np.asarray(C).tolist(), "D": np.asarray(D).tolist(),
            "kind": controller.kind, "gamma": float(controller.gamma),
            "structure": controller.structure,
            "feedforward": None if ff is None else [ff.gain, ff.damping, ff.stiffness],
            "repetitive": (None if controller.repetitive is None
                           else jsonable(controller.repetitive.as_dict()))}


def _controller(record: dict[str, Any]) -> Any:
    from hystctl.control.controller import Controller
    from hystctl.control.feedforward import PlantInverseFeedforward
    from hystctl.control.repetitive import RepetitiveController

    ff = record.get("feedforward")
    if record.get("structure") == "2dof":
        ctrl = Controller.from_joint(record["A"], record["B"], record["C"], record["D"],
                                     record["kind"], record["gamma"])
    else:
        ctrl = Controller.from_matrices(
            record["A"], record["B"], record["C"], record["D"], record["kind"],
            record["gamma"], structure=record.get("structure", "1dof"),
            feedforward=None if ff is None else PlantInverseFeedforward(*ff))
    rc = record.get("repetitive")
    return ctrl if rc is None else dataclasses.replace(
        ctrl, repetitive=RepetitiveController.from_dict(rc))


def execute(task: Task) -> dict[str, Any]:
    """Run ``task`` and return the command's JSON summary (a pure function of the task)."""
    from hystctl.io.config import from_mapping

    if task.command == "simulate":
        from hystctl.experiments.simulate import SimulateConfig
        from hystctl.experiments.study import StudyRun, execute_run

        cost = task.choices.get("inverse_cost")
        run = StudyRun(from_mapping(SimulateConfig, task.config, "<sweep task>"),
                       task.choices["case"], _controller(task.controller or {}),
                       trace=bool(task.choices.get("trace", False)),
                       inverse_cost=None if cost is None else tuple(cost))
        return execute_run(run, "sweep task")
    if task.command == "synth":
        from hystctl.experiments.synth import SynthConfig, run_synth

        cfg = from_mapping(SynthConfig, task.config, "<sweep task>")
        return run_synth(cfg, task.choices["kind"], task.choices["case"]).summary()
    if task.command == "fit":
        from hystctl.experiments.fit import FitConfig, run_fit, synthetic_experiments
        from hystctl.io.data.dataset import fit_inputs

        cfg = from_mapping(FitConfig, task.config, "<sweep task>")
        fit_exps, val_exps, truth, seed = fit_inputs(cfg, synthetic_experiments)
        return run_fit(cfg, fit_exps, val_exps, truth=truth, seed=seed).summary()
    if task.command == "diagnose":
        from hystctl.experiments.diagnose import DiagnoseConfig, diagnose_summary
        from hystctl.io.data.dataset import read_dataset

        cfg = from_mapping(DiagnoseConfig, task.config, "<sweep task>")
        data = task.choices.get("data")
        return diagnose_summary(cfg, task.choices.get("generator", "hem"),
                                read_dataset(list(data)) if data else None)
    if task.command == "design":
        from hystctl.experiments.simulate import SimulateConfig
        from hystctl.experiments.study import DesignRun, StudyConfig
        from hystctl.experiments.synth import SynthConfig

        study = from_mapping(StudyConfig, {"mismatch": task.config["mismatch"]},
                             "<design task>")
        return DesignRun(from_mapping(SynthConfig, task.config["synth"], "<design task>"),
                         task.choices["kind"], task.choices["structure"], study,
                         from_mapping(SimulateConfig, task.config["simulate"],
                                      "<design task>")).execute()
    raise ValueError(f"command {task.command!r} is not batchable; use one of "
                     f"{', '.join(BATCHABLE)}")


def run_one(task: Task) -> dict[str, Any]:
    """The record of one run: its key, status, summary or error (never raises; the
    failure policy of :func:`hystctl.runtime.guarded`)."""
    try:
        summary = jsonable(execute(task))
        return {"key": task.key, "status": DONE, "summary": summary, "error": ""}
    except Exception as exc:  # noqa: BLE001 - a failed run is recorded, the batch goes on
        return {"key": task.key, "status": FAILED, "summary": {}, "error": failure(exc),
                "traceback": traceback.format_exc(limit=4)}


def file_hashes(paths: Iterable[str | Path]) -> dict[str, str]:
    """SHA-256 of every file under ``paths`` (files or folders), by path [-]."""
    out: dict[str, str] = {}
    for p in paths:
        path = Path(p)
        files = sorted(f for f in path.rglob("*") if f.is_file()) if path.is_dir() else [path]
        for f in files:
            try:
                out[str(f)] = hashlib.sha256(f.read_bytes()).hexdigest()
            except OSError:
                out[str(f)] = "missing"
    return out
