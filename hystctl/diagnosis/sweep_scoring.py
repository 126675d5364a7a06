"""Scoring of the generator sweep (:mod:`hystctl.diagnosis.sweep`): which named causes
are right for a hidden effect, the per-generator confusion matrix and acceptance
criteria (module docstring of :mod:`hystctl.diagnosis.sweep`), and their markdown."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from hystctl.diagnosis import catalogue
from hystctl.diagnosis.catalogue import DENSITY_SHAPE, NONE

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
