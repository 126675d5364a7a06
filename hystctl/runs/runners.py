"""The run engine as a :data:`hystctl.runtime.Runner`: each job (a study run, a design of
``study robust``, a set of the diagnosis sweep) becomes a :class:`Task`, and all of them
run as one content-addressed batch (:func:`run_batch`)."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import Any

from hystctl.runs.engine import BatchOutcome, run_batch
from hystctl.runs.store import Store
from hystctl.runs.task import DONE, Task, controller_record
from hystctl.runtime import Job, Runner


def summaries(outcome: BatchOutcome) -> list[dict[str, Any]]:
    """Each record's summary in task order; a failed run's is ``{"error": ...}``."""
    return [r["summary"] if r["status"] == DONE else {"error": r.get("error", "")}
            for r in outcome.records]


def study_task(run: Any, index: int = 0) -> Task:
    """The ``simulate`` task of a study run (:class:`hystctl.experiments.study.StudyRun`)."""
    from hystctl.io.config import to_mapping
    from hystctl.io.limits import check_resources

    check_resources(run.config, f"study run {index}")  # as every config a user gives
    choices: dict[str, Any] = {"case": run.case, "kind": run.controller.kind}
    if run.trace:
        choices["trace"] = True
    if run.inverse_cost is not None:
        choices["inverse_cost"] = list(run.inverse_cost)
    return Task("simulate", choices, to_mapping(run.config), int(run.config.noise.seed),
                {"run": index}, controller_record(run.controller))


def design_task(design: Any, index: int = 0) -> Task:
    """The ``design`` task of one design of ``study robust``
    (:class:`hystctl.experiments.study.DesignRun`): only what its result depends on, the
    mismatch draws, the loop and the synth config."""
    from hystctl.io.config import to_mapping

    config = {"mismatch": to_mapping(design.study.mismatch),
              "simulate": to_mapping(design.sim), "synth": to_mapping(design.synth)}
    return Task("design", {"kind": design.kind, "structure": design.structure}, config, 0,
                {"design": index})


def diagnosis_task(job: Any, settings: Any = None) -> Task:
    """The ``diagnose`` task of one set of the diagnosis sweep
    (:class:`hystctl.diagnosis.sweep.SweepSet`, or a (generator, spec) pair and the
    settings)."""
    from hystctl.diagnosis.engine import DiagnosisSettings
    from hystctl.diagnosis.sweep import synthetic_spec
    from hystctl.io.config import to_mapping

    if isinstance(job, tuple):
        generator, spec = job
    else:
        generator, spec, settings = job.generator, job.spec, job.settings
    config = {"diagnose": to_mapping(settings or DiagnosisSettings()),
              "synthetic": to_mapping(synthetic_spec(spec))}
    return Task("diagnose", {"generator": generator}, config, int(spec.seed),
                {"generator": generator, "effect": spec.effect, "seed": int(spec.seed)})


def _task_and_reader(job: Job, index: int) -> tuple[Task, Callable[[dict], dict]]:
    """The task of ``job`` and what of its record's summary is the job's own summary."""
    from hystctl.diagnosis.sweep import SweepSet
    from hystctl.experiments.study import DesignRun, StudyRun

    if isinstance(job, StudyRun):
        return study_task(job, index), _same
    if isinstance(job, DesignRun):
        return design_task(job, index), _same
    if isinstance(job, SweepSet):
        return diagnosis_task(job), _sweep_row
    raise TypeError(f"the run engine cannot run a {type(job).__name__}; give a StudyRun, "
                    "a DesignRun or a SweepSet")


def _same(summary: dict) -> dict:
    return summary


def _sweep_row(summary: dict) -> dict:
    return summary["sweep_row"]


def engine_runner(store: Store, *, workers: int = 1, scheduler: str | None = None,
                  numba_cache: str | None = None,
                  progress: Callable[[int], None] | None = None) -> Runner:
    """The run engine as a :data:`~hystctl.runtime.Runner`: every job through
    :func:`run_batch` in one batch (``workers`` local processes, 1: here; or the Dask
    cluster at ``scheduler``); each job's summary as :func:`hystctl.runtime.in_process`
    gives it, a failed run's ``{"error": ...}``."""
    def run(jobs: Sequence[Job]) -> list[dict[str, Any]]:
        readers: list[Callable[[dict], dict]] = []

        def tasks() -> Iterator[Task]:  # made as the engine submits them
            for i, job in enumerate(jobs):
                task, read = _task_and_reader(job, i)
                readers.append(read)
                yield task

        outcome = run_batch(tasks(), store, workers=workers, scheduler=scheduler,
                            numba_cache=numba_cache, progress=progress)
        return [out if "error" in out else read(out)
                for read, out in zip(readers, summaries(outcome), strict=True)]
    return run


#: The engine runner under the names each caller used before there was one type.
simulate_runner = design_runner = diagnosis_runner = engine_runner
