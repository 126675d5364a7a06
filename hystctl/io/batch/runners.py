"""The runners the orchestration is handed (studies, ``study robust``, the diagnosis
sweep): each turns its runs into tasks and runs them as one batch."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from hystctl.io.batch.engine import BatchOutcome, run_batch
from hystctl.io.batch.store import Store
from hystctl.io.batch.task import DONE, FAILED, Task, controller_record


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


def simulate_runner(store: Store, *, workers: int = 1, scheduler: str | None = None,
                    numba_cache: str | None = None,
                    progress: Callable[[int], None] | None = None
                    ) -> Callable[[list], list[dict[str, Any]]]:
    """A runner for the studies (:data:`hystctl.experiments.study.Runner`): every run of
    a study through :func:`run_batch`; a failed run's entry is ``{"error": ...}``."""
    def run(runs: list) -> list[dict[str, Any]]:
        tasks = [study_task(r, i) for i, r in enumerate(runs)]
        outcome = run_batch(tasks, store, workers=workers, scheduler=scheduler,
                            numba_cache=numba_cache, progress=progress)
        return summaries(outcome)
    return run


def design_runner(store: Store, *, workers: int = 1, scheduler: str | None = None,
                  numba_cache: str | None = None,
                  progress: Callable[[int], None] | None = None) -> Callable[..., list[dict]]:
    """A runner for ``study robust`` (:data:`hystctl.experiments.study.DesignRunner`):
    one ``design`` task per (candidate synth config, kind), all in one batch."""
    def run(designs: list[tuple[Any, str]], structure: str, study: Any, sim: Any
            ) -> list[dict[str, Any]]:
        from hystctl.io.config import to_mapping

        # only what a design's result depends on: the mismatch draws, the loop, the synth
        config = {"mismatch": to_mapping(study.mismatch), "simulate": to_mapping(sim)}
        tasks = [Task("design", {"kind": kind, "structure": structure},
                      {**config, "synth": to_mapping(synth)}, 0, {"design": i})
                 for i, (synth, kind) in enumerate(designs)]
        outcome = run_batch(tasks, store, workers=workers, scheduler=scheduler,
                            numba_cache=numba_cache, progress=progress)
        return summaries(outcome)
    return run


def diagnosis_task(job: tuple[str, Any], settings: Any) -> Task:
    """The ``diagnose`` task of one set of the diagnosis sweep: (generator, spec)."""
    from hystctl.diagnosis.engine import DiagnosisSettings
    from hystctl.diagnosis.sweep import synthetic_spec
    from hystctl.io.config import to_mapping

    generator, spec = job
    config = {"diagnose": to_mapping(settings or DiagnosisSettings()),
              "synthetic": to_mapping(synthetic_spec(spec))}
    return Task("diagnose", {"generator": generator}, config, int(spec.seed),
                {"generator": generator, "effect": spec.effect, "seed": int(spec.seed)})


def diagnosis_runner(store: Store, *, workers: int = 1, scheduler: str | None = None,
                     numba_cache: str | None = None) -> Callable[..., list[dict]]:
    """A runner for the diagnosis sweep (:data:`hystctl.diagnosis.sweep.Runner`): one
    ``diagnose`` task per generated set; a set whose diagnosis failed is a row with
    cause ``failed`` and its error (never counted correct)."""
    def run(jobs: list, settings: Any, progress: Callable[[int], None] | None = None
            ) -> list[dict]:
        tasks = [diagnosis_task(job, settings) for job in jobs]
        outcome = run_batch(tasks, store, workers=workers, scheduler=scheduler,
                            numba_cache=numba_cache, progress=progress)
        rows = []
        for (generator, spec), record in zip(jobs, outcome.records, strict=True):
            if record["status"] == DONE:
                rows.append(record["summary"]["sweep_row"])
            else:
                rows.append({"generator": generator, "effect": spec.effect, "seed": spec.seed,
                             "noise": spec.noise, "cause": FAILED, "also": [],
                             "correct": False, "confusion": False, "seconds": 0.0,
                             "regime": "", "noise_rho_M": None, "blas_threads": None,
                             "candidates": [], "error": record.get("error", "")})
        return rows
    return run
