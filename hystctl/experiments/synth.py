"""One synthesis run: weights -> generalized plant -> assumptions -> controller -> analysis.

:func:`run_synth` returns a :class:`SynthResult`; the CLI writes it.  No file I/O here.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from dataclasses import dataclass, field

import numpy as np

from hystctl.control.analysis import LoopAnalysis, analyze, frequency_grid
from hystctl.control.assumptions import AssumptionCheck, check_assumptions, require_assumptions
from hystctl.control.controller import KINDS, STRUCTURES, check_kind
from hystctl.control.feedforward import PlantInverseFeedforward
from hystctl.control.plant import (
    GeneralizedPlant,
    StateCounts,
    build_generalized_plant,
    plant_system,
    state_counts,
)
from hystctl.control.repetitive import RepetitiveSettings
from hystctl.control.repetitive_design import RepetitiveCheck
from hystctl.control.repetitive_design import design as design_repetitive
from hystctl.control.statespace import freqresp_of
from hystctl.control.synthesis import (
    SynthesisResult,
    SynthesisSettings,
    closed_loop_norms,
    h2_synthesis,
    hinf_synthesis,
)
from hystctl.control.twodof import (
    TwoDofWeights,
    build_two_dof_plant,
    design_two_dof_weights,
)
from hystctl.control.weights import WeightsConfig, WeightSet, design_weights
from hystctl.errors import ConfigError, SynthesisError
from hystctl.names import DESIGNS
from hystctl.simulation.closed_loop import CONTROL_RATE
from hystctl.transducer import TransducerParameters


@dataclass(frozen=True)
class AnalysisSettings:
    """Frequency grid of the analysis (config section ``analysis``).

    Attributes
    ----------
    f_min : float
        Lowest grid frequency [Hz].
    f_max : float
        Highest grid frequency [Hz].
    points : int
        Number of log-spaced points (1 Hz and 60 Hz are added) [-].
    sample_rate : float
        Rate at which the loop is also checked ZOH-sampled: the loop's control rate
        (default :data:`~hystctl.simulation.closed_loop.CONTROL_RATE`, the default of
        ``loop.control_rate``; a controller synthesized for a simulation in-process is
        checked at that simulation's ``loop.control_rate``) [Hz].
    """

    f_min: float = 1e-2
    f_max: float = 1e4
    points: int = 2000
    sample_rate: float = CONTROL_RATE

    def __post_init__(self) -> None:
        if not (0 < self.f_min < self.f_max):
            raise ConfigError(f"analysis: need 0 < f_min < f_max, got {self.f_min}, {self.f_max}")
        if not (10 <= self.points <= 100000):
            raise ConfigError(f"analysis.points = {self.points} must be 10..100000")
        if not (math.isfinite(self.sample_rate) and self.sample_rate > 0):
            raise ConfigError(f"analysis.sample_rate = {self.sample_rate} must be a positive "
                              "rate [Hz], e.g. 20000.0")


@dataclass(frozen=True)
class ControllerSettings:
    """The controller's structure (config section ``controller``; ``--structure``
    overrides it).

    Attributes
    ----------
    structure : str
        One of :data:`~hystctl.control.controller.STRUCTURES`: ``1dof`` (the paper's),
        ``feedforward`` or ``2dof`` [-].
    """

    structure: str = "1dof"

    def __post_init__(self) -> None:
        if self.structure not in STRUCTURES:
            raise ConfigError(f"controller.structure = {self.structure!r}; use one of "
                              f"{', '.join(STRUCTURES)}")


@dataclass(frozen=True)
class SynthConfig:
    """The whole ``hystctl synth`` config (configs/synth.yaml).

    Attributes
    ----------
    transducer : TransducerParameters
        Coefficients of the plant (21) [SI].
    weights : WeightsConfig
        The weights of Section 3.2 [SI].
    synthesis : SynthesisSettings
        Gamma search and the treatment of the W_e filter state [-].
    analysis : AnalysisSettings
        Frequency grid of the loop analysis and the sampled-loop check [-].
    two_dof : TwoDofWeights
        The weights of ``--structure 2dof`` that differ from ``weights`` [SI].
    controller : ControllerSettings
        The structure of the controller [-].
    repetitive : RepetitiveSettings
        The plug-in repetitive part added to that structure, and its check
        (:mod:`hystctl.control.repetitive`) [-].

    Examples
    --------
    >>> from hystctl import SynthConfig
    >>> config = SynthConfig()  # the values of configs/synth.yaml
    >>> config.weights.sensor_tone.center, config.weights.error.gain  # [Hz], gamma_e
    (60.0, 1800000.0)
    """

    transducer: TransducerParameters = field(default_factory=TransducerParameters)
    weights: WeightsConfig = field(default_factory=WeightsConfig)
    synthesis: SynthesisSettings = field(default_factory=SynthesisSettings)
    analysis: AnalysisSettings = field(default_factory=AnalysisSettings)
    two_dof: TwoDofWeights = field(default_factory=TwoDofWeights)
    controller: ControllerSettings = field(default_factory=ControllerSettings)
    repetitive: RepetitiveSettings = field(default_factory=RepetitiveSettings)


@dataclass(frozen=True, eq=False)
class SynthResult:
    """Everything one synthesis run produces.

    Attributes
    ----------
    kind, case : str
        ``"h2"`` / ``"hinf"`` and ``"ii"`` / ``"iii"`` [-].
    synthesis : SynthesisResult
        Controller, gamma, Riccati diagnostics.
    plant : GeneralizedPlant
        The scaled generalized plant (23).
    weights : WeightSet
        The realized weights.
    counts : StateCounts
        State counts before / after minimal realization.
    assumptions : list of AssumptionCheck
        A1-A5 with margins.
    analysis : LoopAnalysis
        Sensitivities, margins, norms, stability.
    h2_reference_hinf : float
        Closed-loop H-infinity norm of the H2 design (the automatic gamma_max) [1].
    wall_s : float
        Synthesis wall time (H2 reference included for hinf) [s].
    repetitive : RepetitiveCheck or None
        The stability and robustness check of the repetitive part, if it has one.
    """

    kind: str
    case: str
    synthesis: SynthesisResult
    plant: GeneralizedPlant
    weights: WeightSet
    counts: StateCounts
    assumptions: list[AssumptionCheck]
    analysis: LoopAnalysis
    h2_reference_hinf: float
    wall_s: float
    repetitive: RepetitiveCheck | None = None

    def weight_responses(self) -> dict[str, np.ndarray]:
        """Each weight's complex gain on the analysis grid (``analysis.frequency``) [its unit]."""
        f = self.analysis.frequency
        return {name: freqresp_of(w, f)[:, 0, 0] for name, w in self.weights.items()}

    def summary(self) -> dict:
        """The ``--json`` summary."""
        a = self.analysis
        return {
            "kind": self.kind,
            "case": self.case,
            "gamma": self.synthesis.gamma,
            "gamma_opt": None if math.isnan(self.synthesis.gamma_opt) else self.synthesis.gamma_opt,
            "closed_loop_h2": a.h2_norm,
            "closed_loop_hinf": a.hinf_norm,
            "closed_loop_hinf_grid": a.hinf_grid,
            "states": dataclasses.asdict(self.counts),
            "controller_states": self.synthesis.controller.n_states,
            "structure": self.synthesis.controller.structure,
            "inputs": list(self.synthesis.controller.inputs),
            "stable": a.stable,
            "spectral_abscissa": a.spectral_abscissa,
            "controller_stable": self.synthesis.controller.is_stable(),
            "margins": a.margins,
            "max_S_db": a.max_S_db,
            "delay_margin_s": a.delay_margin_s,
            "sampled": {"rate_hz": a.sample_rate, "spectral_radius": a.sampled_radius,
                        "stable": a.sampled_radius < 1.0, "max_S_db": a.sampled_max_S_db},
            "S_1hz": a.S_1hz,
            "S_60hz": a.S_60hz,
            "Sd_max_0_350": a.Sd_max_0_350,
            "Sd_attenuation_0_350_db": a.Sd_attenuation_0_350_db,  # deprecated alias
            "max_Sd_over_P_0_350_db": a.max_Sd_over_P_0_350_db,
            "Sd_over_P_peak_hz": a.Sd_over_P_peak_hz,
            "Sd_attenuated_below_hz": a.Sd_attenuated_below_hz,
            "max_Sd_0_350_db": a.max_Sd_0_350_db,
            "spectral_radius_XY": self.synthesis.spectral_radius,
            "riccati_condition": {r.name: r.condition for r in self.synthesis.riccati},
            "assumptions": {c.name: {"passed": c.passed, "margin": c.margin,
                                     "enforced": c.enforced, "tolerance": c.tolerance}
                            for c in self.assumptions},
            "filter_treatment": self.synthesis.filter_treatment,
            "wall_s": self.wall_s,
            "repetitive": self._repetitive_summary(),
        }

    def _repetitive_summary(self) -> dict | None:
        rc = self.synthesis.controller.repetitive
        if rc is None or self.repetitive is None:
            return None
        return {**self.repetitive.as_dict(), "samples_per_period": rc.period,
                "stroke_frequency_hz": rc.stroke_frequency, "rate_hz": rc.rate,
                "q_taps": int(rc.q.size), "learning_taps": int(rc.l.size),
                "margin": rc.margin, "injects": "reference" if rc.reference else "error",
                "judge_after_periods": rc.judge_after_periods}


def prepare(config: SynthConfig, case: str, structure: str = "1dof"
            ) -> tuple[WeightSet, GeneralizedPlant, list[AssumptionCheck]]:
    """Weights, scaled plant and the assumption report; raises on a violated assumption.

    ``2dof``: the two-measurement plant of :mod:`hystctl.control.twodof`, whose W_e
    state is not the structural filter state, so the full filter equation is checked.
    """
    if case not in DESIGNS:
        raise ConfigError(f"case {case!r}; use 'ii' or 'iii'")
    if structure == "2dof":
        weights = design_two_dof_weights(config.weights, config.two_dof, case)
        plant = build_two_dof_plant(config.transducer, weights, config.two_dof)
        checks = check_assumptions(plant, "full")
        require_assumptions(checks)
        return weights, plant, checks
    weights = design_weights(config.weights, case)
    plant = build_generalized_plant(config.transducer, weights)
    checks = check_assumptions(plant, config.synthesis.filter_treatment)
    require_assumptions(checks)
    return weights, plant, checks


def synthesize(plant: GeneralizedPlant, kind: str, settings: SynthesisSettings
               ) -> tuple[SynthesisResult, float]:
    """The controller of ``kind`` and the H2 design's closed-loop H-infinity norm."""
    check_kind(kind, ConfigError)
    h2 = h2_synthesis(plant, settings)
    _, h2_inf, _ = closed_loop_norms(plant, h2.scaled)
    if kind == "h2":
        return h2, h2_inf
    return hinf_synthesis(plant, settings, gamma_start=h2_inf), h2_inf


def run_synth(config: SynthConfig, kind: str, case: str = "ii",
              source: str | os.PathLike[str] | None = None,
              structure: str | None = None) -> SynthResult:
    """One ``hystctl synth`` run (Section 3): design, synthesize, verify, analyze.

    ``structure`` (:data:`~hystctl.control.controller.STRUCTURES`; None: the config's
    ``controller.structure``): ``1dof`` is the paper's; ``feedforward`` adds the
    model-based feedforward of the reference through the inverse of the config's
    transducer (21) (:mod:`hystctl.control.feedforward`)
    to the same feedback, whose loop (and so every check) it does not change.

    ``source`` is the config file ``config`` was loaded from (None: built-in defaults);
    a :class:`ConfigError` raised during the run (e.g. a weight that passes the field
    checks but cannot be realized) then names the file too, as the loader does for
    field errors.

    Parameters
    ----------
    config : SynthConfig
        Transducer (21), weights, synthesis and analysis settings.
    kind : str
        ``"h2"`` (Theorem 1) or ``"hinf"`` (Theorem 2) [-].
    case : str
        The W_d designed for: ``"ii"`` (inversion error) or ``"iii"`` (uncompensated
        hysteresis); case i runs the case ii design [-].
    source : path, optional
        The config's file, named in errors.
    structure : str, optional
        ``1dof``, ``feedforward`` or ``2dof``; None: ``config.controller.structure``.

    Returns
    -------
    SynthResult
        ``synthesis.controller`` is the :class:`~hystctl.control.controller.Controller`
        K: e [m] -> u [A/m]; ``analysis`` its loop (S, margins, norms).

    Raises
    ------
    ConfigError
        On a weight or setting the synthesis cannot use.
    SynthesisError
        On a violated assumption, an infeasible gamma range, or a closed loop
        that fails verification (unstable, or ||T||_inf > gamma).

    Examples
    --------
    The H2 controller of case ii from the defaults (those of ``configs/synth.yaml``),
    as ``hystctl synth --h2 --case case-ii`` makes it:

    >>> from hystctl import SynthConfig, run_synth
    >>> result = run_synth(SynthConfig(), "h2", "ii")
    >>> K = result.synthesis.controller  # K.system: a python-control StateSpace
    >>> K.kind, K.system.nstates, result.analysis.stable
    ('h2', 32, True)
    >>> print(f"|S(1 Hz)| = {result.analysis.S_1hz:.1g}")  # 0.0072-0.0073 by machine
    |S(1 Hz)| = 0.007
    """
    structure = structure or config.controller.structure
    if structure not in STRUCTURES:
        raise ConfigError(f"unknown structure {structure!r}; use --structure "
                          f"{' or '.join(STRUCTURES)}")
    try:
        result = _run_synth(config, kind, case, structure)
    except ConfigError as exc:
        if source is None:
            raise
        raise ConfigError(f"{source}: {exc}") from None
    ctrl = result.synthesis.controller
    if structure == "feedforward":
        ctrl = dataclasses.replace(ctrl, structure=structure,
                                   feedforward=PlantInverseFeedforward.of(config.transducer))
    check = None
    if config.repetitive.enabled:
        rc, check = design_repetitive(config.repetitive, plant_system(config.transducer),
                                      ctrl.system, ctrl.reference)
        ctrl = dataclasses.replace(ctrl, repetitive=rc)
    return dataclasses.replace(result, repetitive=check,
                               synthesis=dataclasses.replace(result.synthesis,
                                                             controller=ctrl))


def _run_synth(config: SynthConfig, kind: str, case: str, structure: str = "1dof"
               ) -> SynthResult:
    weights, plant, checks = prepare(config, case, structure)
    counts = state_counts(config.transducer, weights, plant)
    settings = config.synthesis
    if structure == "2dof":  # the W_e state is not the structural filter state here
        settings = dataclasses.replace(settings, filter_treatment="full")
    t0 = time.perf_counter()
    result, h2_inf = synthesize(plant, kind, settings)
    wall = time.perf_counter() - t0
    a = config.analysis
    f = frequency_grid(a.f_min, a.f_max, a.points)
    analysis = analyze(config.transducer, plant, result.controller, result.scaled, f,
                       sample_rate=a.sample_rate)
    if not analysis.stable:
        raise SynthesisError(
            f"{kind} controller does not stabilize the loop (spectral abscissa "
            f"{analysis.spectral_abscissa:.3g} 1/s); check the weights"
        )
    if kind == "hinf" and max(analysis.hinf_norm, analysis.hinf_grid) > result.gamma * (1 + 1e-6):
        raise SynthesisError(
            f"verification failed: closed-loop H-infinity norm {analysis.hinf_norm:.6g} "
            f"exceeds gamma = {result.gamma:.6g}; increase synthesis.backoff"
        )
    return SynthResult(kind, case, result, plant, weights, counts, checks, analysis, h2_inf, wall)


def vary(config: SynthConfig, path: str, value: object) -> SynthConfig:
    """A copy of ``config`` with the dotted field ``path`` (e.g. 'weights.sensor_tone.gain') set."""
    head, _, rest = path.partition(".")
    if not rest:
        return dataclasses.replace(config, **{head: value})
    return dataclasses.replace(config, **{head: vary(getattr(config, head), rest, value)})


#: The choices the paper leaves open, and the values docs/weights.md varies them over.
CHOICES: tuple[tuple[str, tuple], ...] = (
    ("weights.sensor_tone.ripple", (0.1, 0.5, 1.0)),
    ("weights.reference.ripple", (0.1, 0.5, 1.0)),
    ("weights.sensor_tone.order", (2, 3, 6)),
    ("weights.sensor_tone.gain", (5e-8, 5e-7, 5e-6)),
    ("weights.reference.gain", (1e-6, 1e-5, 1e-4)),
    ("weights.sensor_noise.gain", (1e-7, 3e-7, 1e-6)),
    ("weights.sensor_noise.cutoff", (5.0, 20.0, 30.0, 2000.0)),
    ("weights.sensor_noise.order", (2, 4)),
    ("weights.disturbance_ii.gain", (1e2, 1e3, 1e4)),
    ("weights.disturbance_ii.order", (1, 2, 4)),
    ("weights.error.pole", (1e-8, 1e-5, 1e-3)),
)


#: Case iii rows: the W_n choices that decide its robustness, and the W_d iii gain.
CHOICES_III: tuple[tuple[str, tuple], ...] = (
    ("weights.sensor_noise.cutoff", (5.0, 20.0, 30.0, 2000.0)),
    ("weights.sensor_noise.gain", (1e-7, 3e-7, 1e-6)),
    ("weights.disturbance_iii.gain", (1e3, 1e4)),
)


def sensitivity_rows(config: SynthConfig | None = None, case: str = "ii",
                     choices: tuple[tuple[str, tuple], ...] = CHOICES) -> list[dict]:
    """Re-synthesize H2 and H-infinity for each choice value; one row per (choice, value)."""
    config = config or SynthConfig()
    rows = []
    for path, values in choices:
        for value in values:
            cfg = vary(config, path, value)
            row: dict = {"choice": path, "value": value}
            for kind in KINDS:
                try:
                    r = run_synth(cfg, kind, case)
                except SynthesisError as exc:
                    row[kind] = {"error": str(exc)}
                    continue
                a = r.analysis
                row[kind] = {"S_1hz": a.S_1hz, "S_60hz": a.S_60hz, "gamma": r.synthesis.gamma,
                             "h2": a.h2_norm, "hinf": a.hinf_norm,
                             "pm": a.margins["phase_margin_deg"], "maxS_db": a.max_S_db,
                             "sampled_db": a.sampled_max_S_db,
                             "sampled_stable": a.sampled_radius < 1.0}
            rows.append(row)
    return rows


def sensitivity_markdown(rows: list[dict]) -> str:
    """The sensitivity table (docs/weights.md prints it) from :func:`sensitivity_rows`."""
    head = ("| choice | value | H2 \\|S\\|(1 Hz) | H2 \\|S\\|(60 Hz) | H2 \\|\\|T\\|\\|_2 "
            "| H2 PM deg | H2 max\\|S\\| dB "
            "| Hinf gamma | Hinf \\|S\\|(1 Hz) | Hinf \\|S\\|(60 Hz) | Hinf \\|\\|T\\|\\|_inf "
            "| Hinf PM deg | Hinf max\\|S\\| dB | 20 kHz ZOH max\\|S\\| dB (H2 / Hinf) |")
    lines = [head, "|" + " --- |" * 14]

    def zoh(d: dict) -> str:
        return f"{d['sampled_db']:.2f}" if d["sampled_stable"] else "unstable"

    for r in rows:
        h2, hi = r["h2"], r["hinf"]
        if "error" in h2 or "error" in hi:
            msg = (h2.get("error") or hi.get("error"))[:80]
            lines.append(f"| `{r['choice']}` | {r['value']:g} | failed: {msg} |" + " |" * 11)
            continue
        lines.append(
            f"| `{r['choice']}` | {r['value']:g} | {h2['S_1hz']:.4g} | {h2['S_60hz']:.4g} | "
            f"{h2['h2']:.4g} | {h2['pm']:.1f} | {h2['maxS_db']:.2f} | {hi['gamma']:.4g} | "
            f"{hi['S_1hz']:.4g} | {hi['S_60hz']:.4g} | {hi['hinf']:.4g} | {hi['pm']:.1f} | "
            f"{hi['maxS_db']:.2f} | {zoh(h2)} / {zoh(hi)} |")
    return "\n".join(lines) + "\n"
