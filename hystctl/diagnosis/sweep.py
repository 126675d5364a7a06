"""Confusion matrix and null false-positive rate of ``diagnose``, per data generator.

For each generator -- ``hem`` (:mod:`hystctl.diagnosis.synthetic`, the model the
diagnosis fits), ``ja`` (:mod:`hystctl.diagnosis.generators.jiles_atherton`, a
different hysteresis family whose spec draws material scales over two decades) and
``bw`` (:mod:`hystctl.diagnosis.generators.bouc_wen`, a third family, its coercive
fields drawn from 10 A/m to 50 kA/m) -- the sweep generates data sets with each
catalogued effect hidden (seeds 1000.., white noise unless ``effect_noise`` says
``ar1``) and null sets (seeds 2000.., alternately AR(1) (even k) and white noise (odd
k)), diagnoses each, and scores the named cause against :data:`ACCEPTED`.  Rows come
back in the order the specs were made (generator, effect, seed; then the nulls),
whichever runner diagnosed them (here, or ``hystctl diagnose-sweep``'s run engine:
local worker processes or a Dask cluster), and every set is diagnosed with one BLAS
thread, so the verdicts do not depend on how the work was split.

The acceptance criteria are judged per generator: every effect named in at
least 5 of 6 seeds (:data:`NAMED_FRACTION` of the seeds run), no effect confused
with another catalogued cause, and at most :data:`FALSE_POSITIVE_LIMIT` of the null
sets named (on a generator of another hysteresis family, :data:`FOREIGN_STATIC`,
naming its static form, ``density_shape``, is right).  Each criterion also says
whether the sweep was as large as the criteria ask (:data:`FULL_SEEDS`,
:data:`FULL_NULL_SEEDS`), so a small run does not pass for a full one.
``hystctl diagnose-sweep`` runs this and writes the result.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from hystctl import runtime
from hystctl.diagnosis.catalogue import NONE
from hystctl.diagnosis.engine import DiagnosisSettings, diagnose
from hystctl.diagnosis.generators import bouc_wen as bw
from hystctl.diagnosis.generators import jiles_atherton as ja
from hystctl.diagnosis.sweep_scoring import (  # noqa: F401  (re-exported)
    ACCEPTED,
    CATALOGUED,
    COMPOUND_FRACTION,
    COMPOUNDS,
    CRITERIA,
    FALSE_POSITIVE_LIMIT,
    FOREIGN_STATIC,
    FULL_NULL_SEEDS,
    FULL_SEEDS,
    HIDDEN,
    NAMED_FRACTION,
    Criterion,
    GeneratorSweep,
    _confusion_criterion,
    _confusions,
    _criterion_order,
    _extras,
    _false_positive_criterion,
    _hits,
    _matrix,
    _named_criterion,
    _static_form,
    columns_for,
    criteria,
    extra_causes,
    is_confusion,
    is_correct,
    markdown,
    score,
)
from hystctl.diagnosis.synthetic import SyntheticSpec, generate
from hystctl.errors import ConfigError
from hystctl.names import BOTH_GENERATORS, GENERATORS, check_generator
from hystctl.runtime import Runner, numerics_provenance

#: The generators (``hem``, ``ja``, ``bw``) and ``--generator both``
#: (:data:`hystctl.names.GENERATORS`, :data:`hystctl.names.BOTH_GENERATORS`).
BOTH = BOTH_GENERATORS

#: Each generator's spec from a :class:`SyntheticSpec`, and its data set from one.
FROM_SYNTHETIC: dict[str, Callable] = {"hem": lambda spec: spec,
                                       "ja": ja.spec_from_synthetic,
                                       "bw": bw.spec_from_synthetic}
MAKERS: dict[str, Callable] = {"hem": generate,
                               "ja": lambda spec: ja.generate(ja.spec_from_synthetic(spec)),
                               "bw": lambda spec: bw.generate(bw.spec_from_synthetic(spec))}


EFFECT_SEED0, NULL_SEED0 = 1000, 2000
#: The cause of a set whose diagnosis raised (:func:`failed_row`; never counted correct).
FAILED = "failed"
CANDIDATE_KEYS = ("cause", "status", "fingerprint", "fingerprint_after", "holdout_z", "gain",
                  "criterion")


@dataclass(frozen=True)
class SweepSettings:
    """What ``hystctl diagnose-sweep`` runs.

    Attributes
    ----------
    generators : tuple of str
        Data generators, each of :data:`GENERATORS` [-].
    effects : tuple of str
        Hidden effects to run, each of :data:`HIDDEN` (default all: every catalogued
        effect and the :data:`COMPOUNDS`) [-].
    seeds : int
        Seeds per catalogued effect (1000, 1001, ...) [-].
    null_seeds : int
        Null sets (seeds 2000, 2001, ...; AR(1) noise for even k, white for odd) [-].
    jobs : int
        Worker processes of the run engine ``hystctl diagnose-sweep`` uses (1: in
        this process) [-].
    samples_per_cycle : int
        Samples per drive period of every generated set [-].
    effect_noise : str
        Noise of the effect sets, ``white`` or ``ar1`` [-].
    field_noise : float
        White noise on the field channel of every set, a fraction of its range
        (:class:`~hystctl.diagnosis.generators.conditions.LabConditions`; the material
        sees the true field); 0: none, the sets as before [1].
    """

    generators: tuple[str, ...] = BOTH
    effects: tuple[str, ...] = HIDDEN
    seeds: int = FULL_SEEDS
    null_seeds: int = FULL_NULL_SEEDS
    jobs: int = 2
    samples_per_cycle: int = 600
    effect_noise: str = "white"
    field_noise: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "generators", tuple(self.generators))
        object.__setattr__(self, "effects", tuple(self.effects))
        self._check_names()
        self._check_counts()

    def _check_names(self) -> None:
        """The effects and generators: known, some, each once."""
        bad = [e for e in self.effects if e not in HIDDEN]
        if bad or not self.effects or len(set(self.effects)) != len(self.effects):
            raise ConfigError(f"--effect {', '.join(map(repr, bad)) or '(none or repeated)'}: "
                              f"use each of {', '.join(HIDDEN)} at most once")
        unknown = [g for g in self.generators if g not in GENERATORS]
        if unknown or not self.generators:
            raise ConfigError(f"--generator {', '.join(map(repr, unknown)) or '(none)'}: "
                              f"use {', '.join(GENERATORS)}, both or all")
        if len(set(self.generators)) != len(self.generators):
            raise ConfigError("--generator: name each generator once")

    def _check_counts(self) -> None:
        """The seed, job and sample counts and the effect noise."""
        for name, low in (("seeds", 0), ("null_seeds", 0), ("jobs", 1),
                          ("samples_per_cycle", 40)):
            if getattr(self, name) < low:
                raise ConfigError(f"--{name.replace('_', '-')} {getattr(self, name)}: must be "
                                  f">= {low}")
        if self.seeds == 0 and self.null_seeds == 0:
            raise ConfigError("--seeds 0 and --null-seeds 0: nothing to run; give at least "
                              "one effect seed or one null seed")
        if self.effect_noise not in ("white", "ar1"):
            raise ConfigError(f"--effect-noise {self.effect_noise!r}: use white or ar1")
        if not 0.0 <= self.field_noise <= 0.1:  # NaN fails too
            raise ConfigError(f"--field-noise {self.field_noise}: give a fraction of the "
                              "field range in [0, 0.1], e.g. 0.005 (0.5 %)")

    def runs(self) -> int:
        """Data sets the sweep diagnoses [-]."""
        return len(self.generators) * (len(self.effects) * self.seeds + self.null_seeds)


def null_spec(seed: int, samples_per_cycle: int = 600, generator: str = "hem",
              field_noise: float = 0.0):
    """The k-th null set: seed 2000 + k, AR(1) noise for even k, white for odd [-]."""
    return _spec(generator, NONE, NULL_SEED0 + seed, "ar1" if seed % 2 == 0 else "white",
                 samples_per_cycle, field_noise)


def effect_spec(effect: str, seed: int, samples_per_cycle: int = 600,
                noise: str = "white", generator: str = "hem", field_noise: float = 0.0):
    """The k-th set with ``effect`` hidden: seed 1000 + k, white noise by default [-]."""
    return _spec(generator, effect, EFFECT_SEED0 + seed, noise, samples_per_cycle,
                 field_noise)


def _spec(generator: str, effect: str, seed: int, noise: str, samples_per_cycle: int,
          field_noise: float = 0.0):
    spec = SyntheticSpec(effect=effect, seed=seed, noise=noise,
                         samples_per_cycle=samples_per_cycle, field_noise=field_noise)
    return FROM_SYNTHETIC[check_generator(generator)](spec)


def generator_set(value: str) -> tuple[str, ...]:
    """The generators a sweep's ``--generator`` names: one of :data:`GENERATORS`,
    ``both`` (:data:`BOTH`, hem and ja, as before bw existed) or ``all``."""
    if value in ("both", "all"):
        return BOTH if value == "both" else GENERATORS
    if value not in GENERATORS:
        raise ConfigError(f"--generator {value!r}: use {', '.join(GENERATORS)}, both or all")
    return (value,)


def dataset(generator: str, spec: SyntheticSpec):
    """The data set of ``spec`` made by ``generator`` (``hem``; ``ja`` or ``bw`` through
    their ``spec_from_synthetic``)."""
    return MAKERS[check_generator(generator)](spec)


def synthetic_spec(spec) -> SyntheticSpec:
    """The :class:`SyntheticSpec` a sweep's spec (HEM, Jiles-Atherton or Bouc-Wen) is made
    from: the sweep's JA and BW specs are their generator's ``spec_from_synthetic`` of it,
    lab conditions included, so one config section names any [-]."""
    if isinstance(spec, SyntheticSpec):
        return spec
    if not isinstance(spec, (ja.JASpec, bw.BWSpec)):
        raise ConfigError(f"not a generator spec: {type(spec).__name__}")
    lab = spec.conditions
    return SyntheticSpec(effect=spec.effect, seed=spec.seed, noise=spec.noise,
                         noise_level=spec.noise_level, ar_coefficient=spec.ar_coefficient,
                         effect_min=spec.effect_min, effect_max=spec.effect_max,
                         samples_per_cycle=spec.samples_per_cycle,
                         field_noise=lab.field_noise, quantization=lab.quantization,
                         drift=lab.drift)


def specs(settings: SweepSettings) -> list[tuple[str, object]]:
    """(generator, spec) of every set, in row order."""
    out = []
    for g in settings.generators:
        out += [(g, effect_spec(e, k, settings.samples_per_cycle, settings.effect_noise, g,
                                settings.field_noise))
                for e in settings.effects for k in range(settings.seeds)]
        out += [(g, null_spec(k, settings.samples_per_cycle, g, settings.field_noise))
                for k in range(settings.null_seeds)]
    return out




def sweep_row(generator: str, spec, result, seconds: float) -> dict:
    """The row of the sweep table of one diagnosed set: what was hidden, what was named,
    whether it is right (:data:`ACCEPTED`), the candidates' verdicts."""
    also = [c.cause for c in result.also if c.accepted]  # the accepted further causes
    return {"generator": generator, "effect": spec.effect, "seed": spec.seed,
            "noise": spec.noise, "cause": result.cause, "also": also,
            "correct": is_correct(spec.effect, result.cause, generator, also),
            "confusion": is_confusion(spec.effect, result.cause, generator),
            "seconds": seconds, "regime": getattr(result, "regime", ""),
            "noise_rho_M": getattr(result, "noise_rho_M", math.nan),
            "blas_threads": numerics_provenance()["blas_threads"],
            "candidates": [{k: c.row().get(k) for k in CANDIDATE_KEYS}
                           for c in result.candidates if getattr(c, "fit", None) is not None]}


def run_one(job: tuple[str, object], settings: DiagnosisSettings | None = None) -> dict:
    """Generate and diagnose one set; the row of the sweep table."""
    generator, spec = job
    t0 = time.perf_counter()
    r = diagnose(dataset(generator, synthetic_spec(spec)).experiments, settings)
    return sweep_row(generator, spec, r, time.perf_counter() - t0)


@dataclass(frozen=True)
class SweepSet:
    """One set of the sweep, a :class:`~hystctl.runtime.Job`: generate it and diagnose it
    (:func:`run_one`); its summary is the set's row (:func:`sweep_row`).

    Attributes
    ----------
    generator : str
        One of :data:`GENERATORS` [-].
    spec : SyntheticSpec or generator spec
        The set (:func:`effect_spec`, :func:`null_spec`) [-].
    settings : DiagnosisSettings or None
        The diagnosis settings (None: the defaults) [-].
    """

    generator: str
    spec: object
    settings: DiagnosisSettings | None = None

    def execute(self) -> dict:
        return run_one((self.generator, self.spec), self.settings)


def failed_row(job: SweepSet, error: str) -> dict:
    """The row of a set whose diagnosis raised: cause ``failed`` and its error (never
    counted correct)."""
    spec = job.spec
    return {"generator": job.generator, "effect": spec.effect, "seed": spec.seed,
            "noise": spec.noise, "cause": FAILED, "also": [], "correct": False,
            "confusion": False, "seconds": 0.0, "regime": "", "noise_rho_M": None,
            "blas_threads": None, "candidates": [], "error": error}


def in_process(progress: Callable[[int], None] | None = None) -> Runner:
    """The :data:`~hystctl.runtime.Runner` that diagnoses the sets here, one BLAS thread."""
    return runtime.in_process(progress, threads=1)




@dataclass(frozen=True)
class SweepResult:
    """Outcome of :func:`sweep`.

    Attributes
    ----------
    settings : SweepSettings
    rows : tuple of dict
        One per data set, in spec order (:func:`specs`) [various].
    generators : dict
        Generator -> :class:`GeneratorSweep` [-].
    seconds : float
        Wall time of the sweep [s].
    """

    settings: SweepSettings
    rows: tuple[dict, ...]
    generators: dict[str, GeneratorSweep]
    seconds: float

    @property
    def passed(self) -> bool:
        """Every criterion of every generator met [-]."""
        return all(c.passed for g in self.generators.values() for c in g.criteria)

    def summary(self) -> dict:
        """The JSON summary: settings, per-generator results, overall pass [-]."""
        s = self.settings
        return {"settings": {"generators": list(s.generators), "effects": list(s.effects),
                             "seeds": s.seeds,
                             "null_seeds": s.null_seeds, "jobs": s.jobs,
                             "samples_per_cycle": s.samples_per_cycle,
                             "effect_noise": s.effect_noise, "field_noise": s.field_noise},
                "runs": len(self.rows), "passed": self.passed, "seconds": self.seconds,
                "generators": {g: r.summary() for g, r in self.generators.items()}}




def sweep(generators: Sequence[str] = BOTH, seeds: int = FULL_SEEDS,
          null_seeds: int = FULL_NULL_SEEDS, jobs: int = 2, samples_per_cycle: int = 600,
          effect_noise: str = "white", settings: DiagnosisSettings | None = None,
          progress: Callable[[int], None] | None = None,
          effects: Sequence[str] = CATALOGUED, runner: Runner | None = None,
          field_noise: float = 0.0) -> SweepResult:
    """Run the sweep (module docstring); ``progress(1)`` after each diagnosed set."""
    config = SweepSettings(tuple(generators), tuple(effects), seeds, null_seeds, jobs,
                           samples_per_cycle, effect_noise, field_noise)
    return run_sweep(config, settings, progress, runner)


def run_sweep(config: SweepSettings, settings: DiagnosisSettings | None = None,
              progress: Callable[[int], None] | None = None,
              runner: Runner | None = None) -> SweepResult:
    """:func:`sweep` from a :class:`SweepSettings`; the sets are diagnosed by ``runner``
    (:class:`SweepSet` jobs; default: here, one after another; ``config.jobs`` is the
    run engine's workers); a set whose diagnosis raised is its :func:`failed_row`."""
    t0 = time.perf_counter()
    jobs = [SweepSet(g, spec, settings) for g, spec in specs(config)]
    rows = [failed_row(job, out["error"]) if "error" in out else out
            for job, out in zip(jobs, (runner or in_process(progress))(jobs), strict=True)]
    every = set(config.effects) >= set(CATALOGUED)
    scored = {g: score(g, rows, config.seeds, config.null_seeds, every)
              for g in config.generators}
    return SweepResult(config, tuple(rows), scored, time.perf_counter() - t0)


