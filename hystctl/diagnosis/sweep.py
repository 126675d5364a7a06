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
from hystctl.diagnosis import catalogue
from hystctl.diagnosis.catalogue import DENSITY_SHAPE, NONE
from hystctl.diagnosis.engine import DiagnosisSettings, diagnose
from hystctl.diagnosis.generators import bouc_wen as bw
from hystctl.diagnosis.generators import jiles_atherton as ja
from hystctl.diagnosis.synthetic import SyntheticSpec, generate
from hystctl.errors import ConfigError
from hystctl.names import BOTH_GENERATORS, GENERATORS, check_generator
from hystctl.runtime import Runner, numerics_provenance

#: The effects the generators hide, one row of the confusion matrix each (plus ``none``).
CATALOGUED = ("rate_dependence", "thermal_relaxation", "lognormal_coercivity",
              "quartic_magnetostriction", "sensor_delay", "sensor_offset")

#: Compound effects the sweep hides (two causes at once, each at the strength its own
#: set would have from the same seed): a delay on a dynamic loss, whose lags the
#: model-free test cannot tell apart, and an offset on a dynamic loss.
COMPOUNDS = ("rate_dependence+sensor_delay", "rate_dependence+sensor_offset")

#: Every hidden effect a sweep can run: the catalogued ones, then the compounds.
HIDDEN = CATALOGUED + COMPOUNDS

#: Named causes that count as correct for a hidden effect.  The lognormal density is
#: the parametric special case of the nonparametric ``density_shape``, so naming the
#: general form for it is right; every other effect must be named as itself.
ACCEPTED: dict[str, tuple[str, ...]] = {
    **{effect: (effect,) for effect in CATALOGUED},
    "lognormal_coercivity": ("lognormal_coercivity", "density_shape"),
    NONE: (NONE,),
}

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

#: Generators whose static hysteresis family is not the model ``diagnose`` fits.  On
#: their data the parametric HEM's static form is wrong in every set, null or not, by
#: construction (a Jiles-Atherton loop is no normal-density HEM loop: on the JA nulls
#: the general density predicts the held-out files 25-65 % better, z up to ~200; a
#: Bouc-Wen loop, a sheared parallelogram with an arctan anhysteretic, is none either).
#: Naming the general density there (``density_shape``) states that true difference,
#: so it is scored right on a null and is no confusion on an effect set; the hidden
#: effect then counts as named when ``density_shape`` leads and the effect is in
#: ``also``.  On ``hem`` data, whose static form is the model's own, it stays a false
#: positive.  The nulls naming only the static form are counted beside the criterion
#: (:attr:`GeneratorSweep.static_form_nulls`).
FOREIGN_STATIC = frozenset({"ja", "bw"})

NAMED_FRACTION = 5 / 6
"""Fraction of an effect's seeds that must name it (5 of 6) [1]."""

COMPOUND_FRACTION = 4 / 6
"""Fraction of a compound effect's seeds that must name both its causes (4 of 6) [1]."""

FALSE_POSITIVE_LIMIT = 0.05
"""Largest acceptable fraction of null sets with a cause named [1]."""

FULL_SEEDS = 6
"""Seeds per effect the criterion asks for [-]."""

FULL_NULL_SEEDS = 40
"""Null seeds the criterion asks for [-]."""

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
    """

    generators: tuple[str, ...] = BOTH
    effects: tuple[str, ...] = HIDDEN
    seeds: int = FULL_SEEDS
    null_seeds: int = FULL_NULL_SEEDS
    jobs: int = 2
    samples_per_cycle: int = 600
    effect_noise: str = "white"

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

    def runs(self) -> int:
        """Data sets the sweep diagnoses [-]."""
        return len(self.generators) * (len(self.effects) * self.seeds + self.null_seeds)


def null_spec(seed: int, samples_per_cycle: int = 600, generator: str = "hem"):
    """The k-th null set: seed 2000 + k, AR(1) noise for even k, white for odd [-]."""
    return _spec(generator, NONE, NULL_SEED0 + seed, "ar1" if seed % 2 == 0 else "white",
                 samples_per_cycle)


def effect_spec(effect: str, seed: int, samples_per_cycle: int = 600,
                noise: str = "white", generator: str = "hem"):
    """The k-th set with ``effect`` hidden: seed 1000 + k, white noise by default [-]."""
    return _spec(generator, effect, EFFECT_SEED0 + seed, noise, samples_per_cycle)


def _spec(generator: str, effect: str, seed: int, noise: str, samples_per_cycle: int):
    spec = SyntheticSpec(effect=effect, seed=seed, noise=noise,
                         samples_per_cycle=samples_per_cycle)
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
        out += [(g, effect_spec(e, k, settings.samples_per_cycle, settings.effect_noise, g))
                for e in settings.effects for k in range(settings.seeds)]
        out += [(g, null_spec(k, settings.samples_per_cycle, g))
                for k in range(settings.null_seeds)]
    return out


def is_correct(effect: str, cause: str, generator: str = "hem",
               also: Sequence[str] = ()) -> bool:
    """Whether naming ``cause`` (and ``also``) for hidden ``effect`` in data made by
    ``generator`` is right (:data:`ACCEPTED`, :data:`FOREIGN_STATIC`)."""
    if catalogue.is_compound(effect):
        named = set(catalogue.parts(cause)) | {p for a in also for p in catalogue.parts(a)}
        return all(bool(named & set(ACCEPTED.get(p, (p,)))) for p in catalogue.parts(effect))
    if cause in ACCEPTED.get(effect, (effect,)):
        return True
    if generator not in FOREIGN_STATIC or cause != DENSITY_SHAPE:
        return False
    return not set(also) - {DENSITY_SHAPE} if effect == NONE else effect in also


def extra_causes(effect: str, cause: str, generator: str = "hem",
                 also: Sequence[str] = ()) -> tuple[str, ...]:
    """The causes a row names beside the hidden ones (``cause`` and ``also``): not a
    confusion, but said; the static form of a :data:`FOREIGN_STATIC` generator is not
    counted [-]."""
    hidden = {a for p in catalogue.parts(effect) for a in ACCEPTED.get(p, (p,))}
    named = [p for c in (cause, *also) for p in catalogue.parts(c)]
    skip = hidden | ({DENSITY_SHAPE} if generator in FOREIGN_STATIC else set())
    return tuple(dict.fromkeys(p for p in named if p not in skip))


def is_confusion(effect: str, cause: str, generator: str = "hem") -> bool:
    """A hidden effect named as another catalogued cause (a miss, ``none``, is not one;
    nor is the static form of a :data:`FOREIGN_STATIC` generator)."""
    if generator in FOREIGN_STATIC and cause == DENSITY_SHAPE:
        return False
    if catalogue.is_compound(effect):  # a confusion names none of its causes
        hidden = {a for p in catalogue.parts(effect) for a in ACCEPTED.get(p, (p,))}
        return cause != NONE and not set(catalogue.parts(cause)) & hidden
    return effect != NONE and cause != NONE and not is_correct(effect, cause)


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
class Criterion:
    """One of the sweep's acceptance criteria, judged on one generator's rows.

    Attributes
    ----------
    name : str
        ``named``, ``no_confusion`` or ``false_positives`` [-].
    passed : bool
        Whether the rows meet it [-].
    full_size : bool
        Whether the sweep was as large as this criterion asks [-].
    detail : str
        What was counted, in words [-].
    """

    name: str
    passed: bool
    full_size: bool
    detail: str


@dataclass(frozen=True)
class GeneratorSweep:
    """The scored rows of one generator.

    Attributes
    ----------
    generator : str
        One of :data:`GENERATORS` [-].
    effects : tuple of str
        Matrix rows: hidden effects, then ``none`` [-].
    columns : tuple of str
        Matrix columns: the catalogue's causes, any other cause named, then ``none`` [-].
    matrix : dict
        Hidden effect -> named cause -> count [-].
    hits : dict
        Hidden effect -> sets scored correct (:data:`ACCEPTED`) [-].
    runs : dict
        Hidden effect -> sets run [-].
    confusions : tuple of dict
        Rows whose hidden effect was named as another catalogued cause [-].
    null_runs : int
        Null sets run [-].
    false_positives : int
        Null sets scored wrong: a cause named, except the static form of a
        :data:`FOREIGN_STATIC` generator (:func:`is_correct`) [-].
    false_positive_rate : float
        ``false_positives / null_runs`` (NaN without null sets) [1].
    static_form_nulls : int
        Null sets naming ``density_shape`` and nothing else (a false positive on
        ``hem``, the generator's true static form on :data:`FOREIGN_STATIC` ones) [-].
    extra : tuple of dict
        Effect sets naming a further cause beside the hidden one(s)
        (:func:`extra_causes`; not part of the criteria, reported) [-].
    criteria : tuple of Criterion
    seconds : float
        Summed diagnosis time of the generator's rows [s].
    """

    generator: str
    effects: tuple[str, ...]
    columns: tuple[str, ...]
    matrix: dict[str, dict[str, int]]
    hits: dict[str, int]
    runs: dict[str, int]
    confusions: tuple[dict, ...]
    null_runs: int
    false_positives: int
    false_positive_rate: float
    criteria: tuple[Criterion, ...]
    seconds: float
    static_form_nulls: int = 0
    extra: tuple[dict, ...] = ()

    def summary(self) -> dict:
        """JSON-ready fields (criteria as name -> {passed, full_size, detail})."""
        return {"generator": self.generator, "effects": list(self.effects),
                "columns": list(self.columns), "matrix": self.matrix, "hits": self.hits,
                "runs": self.runs, "confusions": list(self.confusions),
                "null_runs": self.null_runs, "false_positives": self.false_positives,
                "false_positive_rate": self.false_positive_rate,
                "static_form_nulls": self.static_form_nulls,
                "extra": list(self.extra),
                "criteria": {c.name: {"passed": c.passed, "full_size": c.full_size,
                                      "detail": c.detail} for c in self.criteria},
                "seconds": self.seconds}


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
                             "effect_noise": s.effect_noise},
                "runs": len(self.rows), "passed": self.passed, "seconds": self.seconds,
                "generators": {g: r.summary() for g, r in self.generators.items()}}


def columns_for(rows: Sequence[dict]) -> tuple[str, ...]:
    """The catalogue's causes, any other cause the rows name (sorted), then ``none``."""
    known = tuple(c for c in catalogue.CAUSES if c != NONE)
    extra = sorted({r["cause"] for r in rows} - set(known) - {NONE})
    return (*known, *extra, NONE)


def _matrix(mine: Sequence[dict], effects: tuple[str, ...],
            columns: tuple[str, ...]) -> dict[str, dict[str, int]]:
    """Hidden effect -> named cause -> count of ``mine`` [-]."""
    matrix = {e: {c: 0 for c in columns} for e in effects}
    for r in mine:
        matrix[r["effect"]][r["cause"]] += 1
    return matrix


def _hits(mine: Sequence[dict], effects: tuple[str, ...], generator: str) -> dict[str, int]:
    """Hidden effect -> rows of ``mine`` that name it right (:func:`is_correct`) [-]."""
    return {e: sum(1 for r in mine if r["effect"] == e
                   and is_correct(e, r["cause"], generator, r.get("also", ())))
            for e in effects}


def _confusions(mine: Sequence[dict], generator: str) -> tuple[dict, ...]:
    """Effect, seed, noise and cause of each row of ``mine`` that is a confusion [-]."""
    return tuple({k: r[k] for k in ("effect", "seed", "noise", "cause")}
                 for r in mine if is_confusion(r["effect"], r["cause"], generator))


def _static_form(mine: Sequence[dict]) -> int:
    """Null rows of ``mine`` that name only ``density_shape`` [-]."""
    return sum(1 for r in mine if r["effect"] == NONE and r["cause"] == DENSITY_SHAPE
               and not set(r.get("also", ())) - {DENSITY_SHAPE})


def _extras(mine: Sequence[dict], generator: str) -> tuple[dict, ...]:
    """Effect, seed and the extra causes (:func:`extra_causes`) of each effect row that
    names some [-]."""
    return tuple({"effect": r["effect"], "seed": r["seed"], "extra": list(x)}
                 for r in mine if r["effect"] != NONE
                 and (x := extra_causes(r["effect"], r["cause"], generator, r.get("also", ()))))


def score(generator: str, rows: Sequence[dict], seeds: int, null_seeds: int,
          all_effects: bool = True) -> GeneratorSweep:
    """Confusion matrix, hits, confusions, false positives and criteria of ``rows``."""
    mine = [r for r in rows if r["generator"] == generator]
    effects = tuple(e for e in HIDDEN if any(r["effect"] == e for r in mine)) + (NONE,)
    columns = columns_for(mine)
    matrix = _matrix(mine, effects, columns)
    runs = {e: sum(matrix[e].values()) for e in effects}
    hits = _hits(mine, effects, generator)
    confusions = _confusions(mine, generator)
    nulls = runs[NONE]
    fp = nulls - hits[NONE]
    rate = fp / nulls if nulls else math.nan
    static_form = _static_form(mine)
    crit = criteria(effects, hits, runs, confusions, fp, nulls, seeds if all_effects else 0,
                    null_seeds, static_form if generator in FOREIGN_STATIC else 0)
    extra = _extras(mine, generator)
    return GeneratorSweep(generator, effects, columns, matrix, hits, runs, confusions, nulls,
                          fp, rate, crit, float(sum(r["seconds"] for r in mine)), static_form,
                          extra)


def _named_criterion(hidden: list[str], hits, runs, seeds: int) -> Criterion:
    """The ``named`` criterion: every hidden effect named in enough of its seeds."""
    per_effect = max(runs[e] for e in hidden) if hidden else 0
    need = math.ceil(NAMED_FRACTION * per_effect - 1e-9)
    both = math.ceil(COMPOUND_FRACTION * per_effect - 1e-9)
    short = [f"{e} {hits[e]}/{runs[e]}" for e in hidden
             if hits[e] < (both if catalogue.is_compound(e) else need)]
    pairs = f"; each compound with both causes in >= {both}" if any(
        catalogue.is_compound(e) for e in hidden) else ""
    return Criterion(
        "named", bool(hidden) and not short, seeds >= FULL_SEEDS,
        (f"every effect named in >= {need} of {per_effect} seeds{pairs}"
         if hidden and not short else
         "no effect sets run" if not hidden else f"named too rarely: {', '.join(short)}"))


def _confusion_criterion(hidden: list[str], confusions, seeds: int) -> Criterion:
    """The ``no_confusion`` criterion: no hidden effect named as another cause."""
    return Criterion(
        "no_confusion", bool(hidden) and not confusions, seeds >= FULL_SEEDS,
        "no effect sets run" if not hidden else
        "; ".join(f"{c['effect']} seed {c['seed']} named {c['cause']}" for c in confusions)
        or "no effect named as another cause")


def _false_positive_criterion(fp: int, nulls: int, null_seeds: int,
                              static_form: int) -> Criterion:
    """The ``false_positives`` criterion: few enough null sets named a cause."""
    limit = math.floor(FALSE_POSITIVE_LIMIT * nulls + 1e-9)
    return Criterion(
        "false_positives", nulls > 0 and fp <= limit, null_seeds >= FULL_NULL_SEEDS,
        (f"{fp}/{nulls} null sets named a cause (at most {limit} allowed)"
         + (f"; {static_form} more named only `density_shape`, this generator's static "
            "form" if static_form else "")) if nulls else "no null sets run")


def criteria(effects, hits, runs, confusions, fp, nulls, seeds, null_seeds,
             static_form: int = 0) -> tuple[Criterion, ...]:
    """The sweep's three criteria (module docstring).

    ``seeds`` is the effect seeds per effect, 0 when not every catalogued effect ran
    (then the effect criteria are judged on what ran but are not full size);
    ``static_form`` the nulls of a :data:`FOREIGN_STATIC` generator naming only its
    static form (scored right, and said in the detail).
    """
    hidden = [e for e in effects if e != NONE]
    named = _named_criterion(hidden, hits, runs, seeds)
    confused = _confusion_criterion(hidden, confusions, seeds)
    false_pos = _false_positive_criterion(fp, nulls, null_seeds, static_form)
    return named, confused, false_pos


def sweep(generators: Sequence[str] = BOTH, seeds: int = FULL_SEEDS,
          null_seeds: int = FULL_NULL_SEEDS, jobs: int = 2, samples_per_cycle: int = 600,
          effect_noise: str = "white", settings: DiagnosisSettings | None = None,
          progress: Callable[[int], None] | None = None,
          effects: Sequence[str] = CATALOGUED, runner: Runner | None = None) -> SweepResult:
    """Run the sweep (module docstring); ``progress(1)`` after each diagnosed set."""
    config = SweepSettings(tuple(generators), tuple(effects), seeds, null_seeds, jobs,
                           samples_per_cycle, effect_noise)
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


CRITERIA = ("named", "no_confusion", "false_positives")
"""The criteria's names, in the order they are reported [-]."""


def _criterion_order(name: str) -> int:
    return CRITERIA.index(name) if name in CRITERIA else len(CRITERIA)


def markdown(summary: dict) -> str:
    """Both confusion matrices and the criteria verdicts, from :meth:`SweepResult.summary`."""
    lines = []
    for g, r in summary["generators"].items():
        cols = r["columns"]
        lines += [f"**Generator `{g}`** (rows: hidden effect; columns: named cause; "
                  "correct: hits / runs)", "",
                  "| hidden \\ named | " + " | ".join(f"`{c}`" for c in cols) + " | correct |",
                  "|" + " --- |" * (len(cols) + 2)]
        for e in r["effects"]:
            cells = " | ".join(str(r["matrix"][e].get(c, 0)) for c in cols)
            lines.append(f"| `{e}` | {cells} | {r['hits'][e]}/{r['runs'][e]} |")
        rate = r["false_positive_rate"]
        rate_text = "-" if rate is None or rate != rate else f"{rate:.1%}"
        static = r.get("static_form_nulls", 0)
        form = (f"; besides them, {static} named only `density_shape`, the static form of a "
                "generator whose family is not the HEM (scored right)"
                if g in FOREIGN_STATIC else
                f"; of them naming only `density_shape`: {static}")
        lines += ["", f"Null false positives: {r['false_positives']}/{r['null_runs']} "
                  f"({rate_text}){form}; summed diagnosis time {r['seconds']:.0f} s.", ""]
        extra = r.get("extra", [])
        if extra:
            listed = ", ".join(f"{x['effect']} {x['seed']}: {'+'.join(x['extra'])}"
                               for x in extra)
            lines += [f"Effect sets naming a further cause beside the hidden one: "
                      f"{len(extra)} ({listed}); not a confusion, not in the criteria.", ""]
        for name in sorted(r["criteria"], key=_criterion_order):
            c = r["criteria"][name]
            verdict = "pass" if c["passed"] else "FAIL"
            size = "" if c["full_size"] else " (smaller sweep than the criterion asks)"
            lines.append(f"* {name}: **{verdict}**{size} -- {c['detail']}")
        lines.append("")
    return "\n".join(lines)
