"""Studies beyond the paper (``hystctl study NAME``): one function per study, no file I/O.

* ``milling-50hz``: the real 3000 rpm (50 Hz) stroke, with W_r re-centred at 50 Hz
  (Section 3.2: "one would simply change the center point") and every case re-run, beside
  each design's |S| at the stroke and at 60 Hz and the weights' lower bound on |S|;
* ``mismatch``: case ii with the rod's hysteresis parameters perturbed around the
  inverse's (seeded Monte Carlo, uniform within +-spread);
* ``delta-h``: the speed-accuracy trade of Algorithm 1's Delta-H (Section 2.2),
  with the exact inverse, side by side with the inverse's cost per sample;
* ``bias``: sensitivity of the results to the bias field H_0 (Section 2.3 leaves it open);
* ``stroke``: every case and controller under each reading of the paper's reference
  "magnitude" 1e-4 m (peak-to-peak, the default, or amplitude), which decides pass / fail;
* ``scale-factor``: case iii with the scale factor kappa scaled about its chord slope, the
  bias point fixed (the bias study moves H_0 and, through the chord, kappa together);
* ``discrepancy``: the closed-loop consequence of a diagnosed extension: every case with
  the extended model as the rod and the base model's inverse (what trusting the base model
  gives), the extended model as both, and the base model as both (what it promises); at
  the 1 Hz stroke and, where the extension is rate dependent, at the 50 Hz stroke;
* ``round-trip``: a fitted model against the parameter set its data were generated from,
  with the fit's 95 % intervals propagated to the closed-loop peak error;
* ``robust``: a seeded search over the weights the paper leaves open, each candidate
  judged by the fraction of +-10 % mismatch draws that meet 2 um in case ii.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hystctl.control.analysis import response_at
from hystctl.control.analysis import sensitivity as loop_sensitivity
from hystctl.control.controller import KINDS, Controller
from hystctl.errors import ConfigError, SimulationError
from hystctl.experiments.names import STUDIES  # noqa: F401  (re-exported: st.STUDIES)
from hystctl.experiments.simulate import (
    DESIGN_FOR_CASE,
    SimulateConfig,
    nominal_scale_factor,
    probe_peaks,
    run_checked_simulation,
    run_simulation,
    simulation_summary,
)
from hystctl.fitting.hem import hem_observable_parameters, hem_observables
from hystctl.models.extensions import DynamicLoss
from hystctl.models.hem import HomogenizedEnergyModel
from hystctl.models.parameters import HEMParameters, QuadratureSettings
from hystctl.names import DESIGNS
from hystctl.plaindata import jsonable
from hystctl.runtime import Runner, in_process
from hystctl.simulation.closed_loop import CASES, ClosedLoopResult, TrackingTrace, inverse_cost
from hystctl.simulation.ensemble import PASS, UNDETERMINED

PERTURBABLE = ("coercive_field_mean", "remanence", "reciprocal_slope", "coercive_spread",
               "interaction_spread", "density_scale")


@dataclass(frozen=True)
class SpeedStudy:
    """The 3000 rpm stroke (config section ``speed``).

    Attributes
    ----------
    stroke_frequency : float
        Milling frequency; 3000 rpm = 50 Hz [Hz].
    milling_start : float
        Start of the stroke (after the same rest, ramp and hold as at 1 Hz) [s].
    end_time : float
        End of the horizon; metrics after the first period [s].
    synth_config : str
        Synthesis config with W_r centred at ``stroke_frequency`` [-].
    reference_center : float
        W_r centre the synthesis config must have; checked, so the two cannot drift [Hz].
    variants : dict
        Named designs: each maps dotted synthesis-config keys to the values that
        replace those of ``synth_config`` ({} = the config as is); the default is
        configs/study.yaml's pair, and holds ``discrepancy.variant``'s default [-].
    analysis_points : int
        Frequency points of the synthesis' loop analysis; only the controller is
        used here, so a coarse grid saves time [-].
    """

    stroke_frequency: float = 50.0
    milling_start: float = 1.0
    end_time: float = 1.5
    synth_config: str = "configs/synth-50hz.yaml"
    reference_center: float = 50.0
    variants: dict = field(default_factory=lambda: {
        "recentred": {}, "recentred-we-x50": {"weights.error.gain": 9.0e7}})
    analysis_points: int = 200

    def __post_init__(self) -> None:
        if not self.variants or not all(isinstance(v, dict) for v in self.variants.values()):
            raise ConfigError("speed.variants must map names to mappings of synthesis keys")


@dataclass(frozen=True)
class MismatchStudy:
    """Model-mismatch Monte Carlo (config section ``mismatch``).

    Attributes
    ----------
    draws : int
        Number of perturbed rods [-].
    spread : float
        Each parameter is drawn uniformly in [1 - spread, 1 + spread] times the
        inverse's value [1].
    seed : int
        Seed of numpy's default generator [-].
    parameters : tuple of str
        HEMParameters fields perturbed (independently) [-].
    end_time : float
        Shorter horizon to keep the Monte Carlo cheap: two milling periods at
        1 Hz, metrics over the second [s].
    case : str
        Disturbance case simulated, with that case's design (``synth-<kind>-iii.h5``
        for ``case-iii``, else ``-ii``) [-].
    """

    draws: int = 50
    spread: float = 0.10
    seed: int = 20240
    parameters: tuple[str, ...] = PERTURBABLE
    end_time: float = 3.0
    case: str = "case-ii"

    def __post_init__(self) -> None:
        if self.draws < 1:
            raise ConfigError(f"mismatch.draws = {self.draws} must be >= 1")
        if not 0.0 <= self.spread < 1.0:
            raise ConfigError(f"mismatch.spread = {self.spread} must be in [0, 1)")
        for name in self.parameters:
            if name not in PERTURBABLE:
                raise ConfigError(f"mismatch.parameters: unknown {name!r}; use of "
                                  f"{', '.join(PERTURBABLE)}")
        if self.case not in CASES:
            raise ConfigError(f"mismatch.case = {self.case!r}; use one of {', '.join(CASES)}")


@dataclass(frozen=True)
class DeltaHStudy:
    """Delta-H sweep of Algorithm 1 (config section ``delta_h``).

    Attributes
    ----------
    field_steps : tuple of float
        Delta-H values [A/m].
    include_exact : bool
        Add the exact inverse as a last row [-].
    timing_repeats : int
        Repeats of the isolated inverse timing; the median is reported, as an
        indicative number beside the deterministic evaluation count [-].
    """

    field_steps: tuple[float, ...] = (2.0, 10.0, 50.0, 200.0, 1000.0, 5000.0)
    include_exact: bool = True
    timing_repeats: int = 15

    def __post_init__(self) -> None:
        if not self.field_steps or min(self.field_steps) <= 0:
            raise ConfigError("delta_h.field_steps must be a non-empty list of positive fields")
        if self.timing_repeats < 1:
            raise ConfigError(f"delta_h.timing_repeats = {self.timing_repeats} must be >= 1")


@dataclass(frozen=True)
class BiasStudy:
    """Bias-point sensitivity (config section ``bias``).

    Attributes
    ----------
    bias_fields : tuple of float
        H_0 values; M_0 on the initial curve from the demagnetized state [A/m].
    cases : tuple of str
        Cases simulated at each bias [-].
    case_iii_design : str
        Synthesis design ("ii" or "iii") driving case iii here [-].
    """

    bias_fields: tuple[float, ...] = (-2.0e4, -1.0e4, 0.0, 1.0e4, 2.0e4)
    cases: tuple[str, ...] = ("case-ii", "case-iii")
    case_iii_design: str = "iii"

    def __post_init__(self) -> None:
        if self.case_iii_design not in DESIGNS:
            raise ConfigError(f"bias.case_iii_design = {self.case_iii_design!r}; use ii or iii")


def _default_readings() -> dict:
    return {"peak-to-peak": {"stroke": 1.0e-4, "hold_position": 5.0e-5},
            "amplitude": {"stroke": 2.0e-4, "hold_position": 1.0e-4}}


@dataclass(frozen=True)
class StrokeStudy:
    """The two readings of the reference magnitude (config section ``stroke``).

    Attributes
    ----------
    readings : dict
        Name -> {"stroke": peak-to-peak stroke [m], "hold_position": centre of the
        stroke [m]}.  Default: "peak-to-peak" (stroke 1e-4 m about 5e-5 m, r in
        [0, 1e-4] m, the simulate default) and "amplitude" (the "amplitude
        1e-4 m" taken literally: stroke 2e-4 m about 1e-4 m, r in [0, 2e-4] m) [-].
    """

    readings: dict = field(default_factory=_default_readings)

    def __post_init__(self) -> None:
        if not self.readings:
            raise ConfigError("stroke.readings must name at least one reading")
        for name, values in self.readings.items():
            if not isinstance(values, dict) or set(values) != {"stroke", "hold_position"}:
                raise ConfigError(f"stroke.readings.{name} must give exactly stroke [m] and "
                                  "hold_position [m]")
            for key in ("stroke", "hold_position"):
                try:
                    ok = float(values[key]) > 0.0
                except (TypeError, ValueError):
                    ok = False
                if not ok:
                    raise ConfigError(f"stroke.readings.{name}.{key} = {values[key]!r} must be "
                                      "a positive length [m]")


@dataclass(frozen=True)
class ScaleFactorStudy:
    """Scale-factor sensitivity of case iii at the default bias (config ``scale_factor``).

    Attributes
    ----------
    factors : tuple of float
        kappa = factor x the chord slope of the biased loop (loop.scale_factor: null),
        or x loop.scale_factor where the simulate config fixes it [1].
    case : str
        Case simulated; only case iii uses kappa [-].
    """

    factors: tuple[float, ...] = (0.8, 0.9, 1.0, 1.1, 1.2)
    case: str = "case-iii"

    def __post_init__(self) -> None:
        if not self.factors or min(self.factors) <= 0.0:
            raise ConfigError("scale_factor.factors must be a non-empty list of positive "
                              "multipliers, e.g. [0.8, 1.0, 1.2]")
        if self.case not in CASES:
            raise ConfigError(f"scale_factor.case = {self.case!r}; use one of {', '.join(CASES)}")


@dataclass(frozen=True)
class DiscrepancyStudy:
    """What a diagnosed extension changes in the closed loop (config section ``discrepancy``).

    Attributes
    ----------
    cases : tuple of str
        Cases run; case i never touches the material (v = u), so it shows no
        discrepancy by construction, and case iii has no inverse to correct [-].
    variant : str
        The ``speed.variants`` design run at the 50 Hz stroke (the 1 Hz runs use the
        controllers of ``hystctl synth``) [-].
    high_frequency : str
        ``auto``: run the 50 Hz stroke (the ``speed`` section's reference) when the
        extension is rate dependent; ``always``; ``never`` [-].
    min_difference : float
        Smallest extra peak error counted as a measurable discrepancy; below it the
        recovered fraction is not formed (10 nm, 0.5 % of the 2 um tolerance) [m].
    probes : int
        Round-off probes per run (the halved-step check's probes: the same run from
        round-off-perturbed initial states); an extra peak error also has to exceed
        twice the largest spread of the peaks over them to count [-].
    """

    cases: tuple[str, ...] = CASES
    variant: str = "recentred-we-x50"
    high_frequency: str = "auto"
    min_difference: float = 1.0e-8
    probes: int = 3

    def __post_init__(self) -> None:
        unknown = [c for c in self.cases if c not in CASES]
        if not self.cases or unknown:
            raise ConfigError(f"discrepancy.cases = {list(self.cases)!r}; use some of "
                              f"{', '.join(CASES)}")
        if self.high_frequency not in ("auto", "always", "never"):
            raise ConfigError(f"discrepancy.high_frequency = {self.high_frequency!r}; use "
                              "auto, always or never")
        if not (math.isfinite(self.min_difference) and self.min_difference > 0):
            raise ConfigError(f"discrepancy.min_difference = {self.min_difference!r} must be "
                              "a positive length [m], e.g. 1e-8")
        if self.probes < 0:
            raise ConfigError(f"discrepancy.probes = {self.probes!r} must be >= 0, e.g. 3")


@dataclass(frozen=True)
class RoundTripStudy:
    """A fit of generated data against the known set (config section ``round_trip``).

    Attributes
    ----------
    cases : tuple of str
        Cases run; case i never touches the material (v = u) [-].
    quantities : tuple of str
        Fitted observables whose 95 % intervals are propagated (those without an
        interval in the fit result are skipped and named) [-].
    """

    cases: tuple[str, ...] = ("case-ii", "case-iii")
    quantities: tuple[str, ...] = ("chi", "M_irr", "Hc_bar", "b", "b_bar")

    def __post_init__(self) -> None:
        unknown = [c for c in self.cases if c not in CASES]
        if not self.cases or unknown:
            raise ConfigError(f"round_trip.cases = {list(self.cases)!r}; use some of "
                              f"{', '.join(CASES)}")
        known = ("chi", "M_irr", "Hc_bar", "b", "b_bar", "zeta")
        bad = [q for q in self.quantities if q not in known]
        if bad:
            raise ConfigError(f"round_trip.quantities: unknown {bad[0]!r}; use some of "
                              f"{', '.join(known)}")


def _numbers(bounds: Any) -> Any:
    """[lower, upper] with numbers written as text (YAML 1.1 reads 5.0e5 as a string)
    read as floats; anything else is left for the check to refuse."""
    if not isinstance(bounds, (list, tuple)):
        return bounds
    out = []
    for b in bounds:
        try:
            out.append(float(b) if isinstance(b, str) else b)
        except ValueError:
            out.append(b)
    return out


@dataclass(frozen=True)
class RobustStudy:
    """The mismatch-robust weight search (config section ``robust``).

    Candidate 0 is ``synth_config`` as it is; the others draw each weight of ``ranges``
    log-uniformly between its bounds (seeded).  Every candidate is synthesized for H2
    and H-infinity with ``structure``, run nominally in cases i and ii, and in case ii
    over ``draws`` mismatch draws of the ``mismatch`` section (its spread, parameters,
    seed and horizon).

    Attributes
    ----------
    synth_config : str
        The synthesis config the candidates vary [-].
    structure : str
        Controller structure of every candidate (``1dof`` or ``feedforward``) [-].
    candidates : int
        Number of candidates, the config itself included [-].
    draws : int
        Mismatch draws per candidate and controller [-].
    seed : int
        Seed of the candidate draws [-].
    ranges : dict
        Dotted synth key -> [lower, upper] of its log-uniform draw [unit of the key].
    """

    synth_config: str = "configs/synth.yaml"
    structure: str = "feedforward"
    candidates: int = 100
    draws: int = 200
    seed: int = 31
    ranges: dict = field(default_factory=lambda: {
        "weights.sensor_tone.gain": [5.0e-7, 5.0e-5],
        "weights.error.gain": [5.0e5, 5.0e6],
        "weights.sensor_noise.gain": [1.0e-7, 1.0e-6],
        "weights.disturbance_ii.gain": [1.0e2, 1.0e4],
    })

    def __post_init__(self) -> None:
        if self.candidates < 1 or self.draws < 1:
            raise ConfigError("robust.candidates and robust.draws must be >= 1, e.g. 100 "
                              "and 200")
        object.__setattr__(self, "ranges", {k: _numbers(v) for k, v in self.ranges.items()})
        for key, bounds in self.ranges.items():
            if not (isinstance(bounds, (list, tuple)) and len(bounds) == 2
                    and all(isinstance(b, (int, float)) and b > 0 for b in bounds)
                    and bounds[0] <= bounds[1]):
                raise ConfigError(f"robust.ranges.{key} = {bounds!r}: give [lower, upper], "
                                  "both positive, lower <= upper")


@dataclass(frozen=True)
class StudyConfig:
    """The ``hystctl study`` config: the simulation config it varies, one section per study.

    Attributes
    ----------
    simulate_config : str
        The ``hystctl simulate`` config every study starts from [-].
    speed : SpeedStudy
        ``milling-50hz``: the 3000 rpm stroke and its re-centred designs [-].
    mismatch : MismatchStudy
        ``mismatch``: Monte Carlo of the rod's parameters about the inverse's [-].
    delta_h : DeltaHStudy
        ``delta-h``: Algorithm 1's field step against accuracy and cost [-].
    bias : BiasStudy
        ``bias``: the bias point H_0 [-].
    stroke : StrokeStudy
        ``stroke``: the two readings of the reference magnitude [-].
    scale_factor : ScaleFactorStudy
        ``scale-factor``: case iii's kappa about its chord slope [-].
    discrepancy : DiscrepancyStudy
        ``discrepancy``: the closed-loop cost of a diagnosed extension [-].
    round_trip : RoundTripStudy
        ``round-trip``: a fitted model against the set its data came from [-].
    robust : RobustStudy
        ``robust``: the mismatch-robust weight search [-].
    """

    simulate_config: str = "configs/simulate.yaml"
    speed: SpeedStudy = field(default_factory=SpeedStudy)
    mismatch: MismatchStudy = field(default_factory=MismatchStudy)
    delta_h: DeltaHStudy = field(default_factory=DeltaHStudy)
    bias: BiasStudy = field(default_factory=BiasStudy)
    stroke: StrokeStudy = field(default_factory=StrokeStudy)
    scale_factor: ScaleFactorStudy = field(default_factory=ScaleFactorStudy)
    discrepancy: DiscrepancyStudy = field(default_factory=DiscrepancyStudy)
    round_trip: RoundTripStudy = field(default_factory=RoundTripStudy)
    robust: RobustStudy = field(default_factory=RobustStudy)


@dataclass(frozen=True)
class StudyResult:
    """Rows of one study and its headline numbers.

    Attributes
    ----------
    name : str
        Study name [-].
    rows : list of dict
        One row per run; metric keys carry their unit in the name (``_um``, ``_us``) [-].
    summary : dict
        Headline numbers (e.g. median and 95th percentile of the peak error) [-].
    runs : dict
        Representative runs for figures (ClosedLoopResult or TrackingTrace), by label [-].
    """

    name: str
    rows: list[dict]
    summary: dict
    runs: dict = field(default_factory=dict)


def _row(summary: dict, **extra: object) -> dict:
    """One study row from a run's summary (:func:`execute_run`): the run's metrics, its
    verdict, and its settled and ensemble columns where those checks ran
    (``ensemble_<col>_<median|min|max>_um``, ``ensemble_n``)."""
    row = dict(extra)
    row.update({k: summary.get(k) for k in ROW_METRICS})
    if summary.get("settled") is not None:
        row.update({k: summary.get(k) for k in ("settled_max_error_um", "settled_rms_error_um",
                                                "settled", "settled_meets_tolerance")})
    if summary.get("ensemble_verdict") is not None:
        row.update({"ensemble_n": summary["ensemble_max_error_um"]["n"],
                    "ensemble_passing": summary["ensemble_members_passing"]})
        for col in ("max", "rms", "hold_max"):
            st = summary[f"ensemble_{col}_error_um"]
            row.update({f"ensemble_{col}_{k}_um": st[k] for k in ("median", "min", "max")})
    return row


def _with(cfg: SimulateConfig, **sections: dict) -> SimulateConfig:
    """A copy of ``cfg`` with fields of its sections replaced."""
    changes = {name: dataclasses.replace(getattr(cfg, name), **values)
               for name, values in sections.items()}
    return dataclasses.replace(cfg, **changes)


def sensitivity(controller: Controller, sim: SimulateConfig, frequency: float) -> complex:
    """S = 1 / (1 + P K) of ``sim``'s linear loop at ``frequency`` [Hz]
    (:func:`hystctl.control.analysis.sensitivity`); T = 1 - S."""
    return loop_sensitivity(sim.transducer, controller, frequency)


def sensitivity_bound(error_gain: float, error_pole: float, control_weight: float,
                      sim: SimulateConfig, frequency: float) -> float:
    """Best |S| the reference channel allows: 1 / (1 + |W_e P / W_u|^2) at ``frequency``.

    The pointwise minimum over S of |W_e S|^2 + |W_u (1 - S) / P|^2 (the r -> (z_e, z_u)
    part of the cost, in which the W_r gain cancels); W_e = gain / (s + pole) [1].
    """
    s = 2j * math.pi * frequency
    ratio = abs(error_gain / (s + error_pole) * response_at(*sim.transducer.state_space(),
                                                            frequency) / control_weight)
    return float(1.0 / (1.0 + ratio**2))


def run_speed(config: StudyConfig, sim: SimulateConfig,
              controllers: dict[tuple[str, str, str], Controller],
              weights: dict[str, tuple[float, float, float]] | None = None,
              runner: Runner | None = None) -> StudyResult:
    """Every case and controller kind at the 50 Hz stroke, with the 50 Hz designs.

    Each run carries the halved-step check of ``sim.checks`` and, where it is not
    converged, the ensemble; not the no-tone re-run nor the settled metric (whose
    cap counts stroke periods, too short a time at 50 Hz).

    ``controllers`` maps (variant, kind, design) to the controller synthesized
    from ``config.speed.synth_config`` with that variant's overrides; ``weights``
    maps a variant to its (W_e gain [1/(m s)], W_e pole [1/s], W_u [1 per A/m]), for
    the bound on |S| at the stroke frequency.  Each row also carries the design's
    linear |S| at the stroke and at the 60 Hz sensor tone, the quasi-static
    estimate |S(f)| x stroke / 2 of the tracking error, and the part of the sensor
    tone the loop passes into y, |T(60 Hz)| x tone amplitude [um].
    """
    s = config.speed
    cfg = _with(sim, reference={"stroke_frequency": s.stroke_frequency,
                                "milling_start": s.milling_start, "end_time": s.end_time})
    tone = sim.noise.frequency
    # the settling cap counts stroke periods, 0.8 s at 50 Hz: shorter than the slow
    # closed-loop modes, so no settled metric here
    checked = _with(cfg, checks={"no_tone": False, "settled": False})
    jobs: list[tuple[dict, StudyRun | None]] = []
    bounds = {v: sensitivity_bound(*w, sim, s.stroke_frequency)
              for v, w in (weights or {}).items()}
    for variant in s.variants:
        for kind in KINDS:
            for case in CASES:
                design = "iii" if case == "case-iii" else "ii"
                ctrl = controllers.get((variant, kind, design))
                head = {"variant": variant, "case": case, "controller": kind}
                if ctrl is None:
                    jobs.append(({**head, "error": "synthesis failed"}, None))
                    continue
                head.update(_speed_linear(ctrl, sim, cfg, s.stroke_frequency,
                                          bounds.get(variant, math.nan)))
                jobs.append((head, StudyRun(checked, case, ctrl, trace=True)))
    done = _run_in_order(runner or in_process_runner(), jobs)
    rows = _rows_of(done)
    runs = {f"{head['variant']}-{head['case']}-{head['controller']}":
            TrackingTrace.from_dict(out["trace"])
            for head, out in done if out is not None and "error" not in out}
    return StudyResult("milling-50hz", rows, _speed_summary(rows, s, tone, bounds), runs)


def _speed_linear(ctrl: Controller, sim: SimulateConfig, cfg: SimulateConfig,
                  stroke_frequency: float, bound: float) -> dict[str, float]:
    """The linear columns of one :func:`run_speed` row: |S| at the stroke and at the
    sensor tone, the bound on |S| at the stroke, the quasi-static tracking error estimate
    and the tone passed into y [1, um]."""
    s_f = abs(sensitivity(ctrl, sim, stroke_frequency))
    s_t = sensitivity(ctrl, sim, sim.noise.frequency)
    return {"stroke_frequency_hz": stroke_frequency,
            "S_at_stroke": s_f, "S_at_tone": abs(s_t),
            "S_bound_at_stroke": bound,
            "linear_error_estimate_um": s_f * cfg.reference.stroke / 2 * 1e6,
            "tone_in_y_um": abs(1.0 - s_t) * sim.noise.amplitude * 1e6}


def _speed_summary(rows: list[dict], s: SpeedStudy, tone: float,
                   bounds: dict[str, float]) -> dict:
    """The summary of :func:`run_speed`: the runs meeting the tolerance or undetermined
    and the bound on |S| at the stroke of each variant."""
    ok = [r for r in rows if "error" not in r]
    summary: dict = {
        "stroke_frequency_hz": s.stroke_frequency,
        "tone_frequency_hz": tone,
        "cases_meeting_tolerance": sum(r["verdict"] == PASS for r in ok),
        "cases_undetermined": sum(r["verdict"] == UNDETERMINED for r in ok),
        "runs": len(rows),
    }
    summary.update({f"S_bound_{v}": b for v, b in bounds.items()})
    return summary


def perturbed_parameters(nominal: HEMParameters, study: MismatchStudy) -> list[dict]:
    """The seeded draws: each listed parameter times U(1 - spread, 1 + spread)."""
    rng = np.random.default_rng(study.seed)
    draws = []
    for _ in range(study.draws):
        factors = rng.uniform(1.0 - study.spread, 1.0 + study.spread, len(study.parameters))
        draws.append({name: getattr(nominal, name) * float(f)
                      for name, f in zip(study.parameters, factors, strict=True)})
    return draws


@dataclass(frozen=True)
class StudyRun:
    """One closed-loop run of a study: a pure function of its fields (and the seed in
    ``config.noise``), so the run engine may compute it on any worker.

    Attributes
    ----------
    config : SimulateConfig
        The run's config; its ``checks`` section says which checks run with it [-].
    case : str
        Disturbance case [-].
    controller : Controller
        The controller [-].
    trace : bool
        Also return the run's :class:`TrackingTrace` (at most :data:`TRACE_POINTS`
        samples), for a tracking figure [-].
    inverse_cost : tuple or None
        ``delta-h``: (inverse, Delta-H [A/m], timing repeats); also measure the inverse's
        cost per sample on the run's own command signal M_0 + u [-].
    """

    config: SimulateConfig
    case: str
    controller: Controller
    trace: bool = False
    inverse_cost: tuple[str, float, int] | None = None

    def execute(self) -> dict:
        """:func:`execute_run` of this run (a :class:`~hystctl.runtime.Job`)."""
        return execute_run(self)


#: Samples a run's tracking trace keeps for its figure (every k-th sample) [-].
TRACE_POINTS = 6000

#: A study's runs go to a :data:`hystctl.runtime.Runner` (each :class:`StudyRun` is a job):
#: :func:`in_process_runner` runs them here; the CLI hands in the run engine
#: (:mod:`hystctl.runs`: local worker processes or a Dask cluster).

#: The metric columns of a study row (:func:`_row`), as a run's summary names them.
ROW_METRICS = ("max_error_um", "rms_error_um", "hold_max_error_um", "meets_tolerance",
               "unstable", "stopped_at_s", "max_abs_d_A_per_m", "verdict")
FAILED_ROW = {"meets_tolerance": False, "unstable": False, "verdict": "failed"}


def execute_run(run: StudyRun, source: str = "study run") -> dict:
    """The JSON summary of one study run (``hystctl simulate --json``'s keys, plus the
    ``trace`` and the ``inverse_*`` cost where asked), as plain data."""
    cfg = run.config
    res = run_checked_simulation(cfg, run.case, run.controller)
    out = simulation_summary(res, run.case, run.controller.kind, source)
    if run.trace:
        out["trace"] = TrackingTrace.of(res, TRACE_POINTS).as_dict()
    if run.inverse_cost is not None:
        inverse, step, repeats = run.inverse_cost
        model = HomogenizedEnergyModel(cfg.inverse_material or cfg.material, cfg.quadrature)
        targets = res.bias_magnetization + res.u[np.isfinite(res.u)]
        cost = inverse_cost(model, cfg.loop.bias_field, targets, inverse,
                            step if inverse == "algorithm1" else 1.0, repeats)
        out.update({"inverse_us_per_sample": cost["us_per_sample"],
                    "inverse_us_spread": cost["us_per_sample_spread"],
                    "timing_repeats": cost["timing_repeats"],
                    "evaluations_per_sample": cost["evaluations_per_sample"],
                    "inverse_max_abs_error_A_per_m": cost["max_abs_error"]})
    return jsonable(out)


def in_process_runner(advance: Callable[[int], None] | None = None) -> Runner:
    """The :data:`~hystctl.runtime.Runner` that runs the study's runs here, one after
    another; a run that raises is recorded (:func:`hystctl.runtime.guarded`), as the run
    engine records it."""
    return in_process(advance)


def _unchecked(cfg: SimulateConfig) -> SimulateConfig:
    """``cfg`` with every check off: the plain run of :func:`run_simulation`."""
    return _with(cfg, checks={"halved_step": False, "no_tone": False, "settled": False,
                              "ensemble": "never"})


def _num(value: Any) -> float:
    """A summary number (plain JSON: NaN is null) as a float [-]."""
    return math.nan if value is None else float(value)


def run_mismatch(config: StudyConfig, sim: SimulateConfig, controller: Controller,
                 advance: Callable[[int], None] | None = None,
                 runner: Runner | None = None) -> StudyResult:
    """Case ii with the rod perturbed and the inverse nominal; the peak-error distribution.

    The nominal run and the draws run here, one after another (:func:`in_process_runner`),
    or through ``runner`` (local worker processes or a Dask cluster, with
    content-addressed results); the rows are the same.
    """
    s = config.mismatch
    plain = _unchecked(_with(sim, reference={"end_time": s.end_time}))
    nominal = plain.inverse_material or plain.material
    draws = perturbed_parameters(nominal, s)
    runs = [StudyRun(plain, s.case, controller)] + [
        StudyRun(dataclasses.replace(plain, material=dataclasses.replace(nominal, **values),
                                     inverse_material=nominal), s.case, controller)
        for values in draws]
    base, *summaries = (runner or in_process_runner(advance))(runs)
    if "error" in base:
        raise SimulationError(f"mismatch: the nominal run failed: {base['error']}")
    rows = []
    for i, (values, summary) in enumerate(zip(draws, summaries, strict=True)):
        # a draw whose run failed counts as not meeting the tolerance, with its error
        row = {"draw": i, **{f"factor_{k}": v / getattr(nominal, k) for k, v in values.items()},
               **{k: summary.get(k, FAILED_ROW.get(k)) for k in ROW_METRICS}}
        if "error" in summary:
            row["error"] = summary["error"]
        rows.append(row)
    peaks = np.array([_num(r["max_error_um"]) for r in rows])
    stable = np.isfinite(peaks)
    worst = int(np.nanargmax(peaks)) if np.any(stable) else 0
    summary = {
        "draws": s.draws, "spread": s.spread, "seed": s.seed, "case": s.case,
        "parameters": ", ".join(s.parameters), "parameter_count": len(s.parameters),
        "horizon_s": s.end_time,
        "nominal_max_error_um": _num(base["max_error_um"]),
        "median_max_error_um": float(np.median(peaks[stable])) if np.any(stable) else math.nan,
        "p95_max_error_um": float(np.percentile(peaks[stable], 95)) if np.any(stable)
        else math.nan,
        "worst_max_error_um": float(peaks[worst]) if np.any(stable) else math.nan,
        "fraction_meeting_tolerance": float(np.mean([bool(r["meets_tolerance"])
                                                     for r in rows])),
        "unstable_draws": int(np.sum(~stable)),
    }
    return StudyResult("mismatch", rows, summary)


def _run_in_order(runner: Runner, entries: list[tuple[dict, StudyRun | None]]
                  ) -> list[tuple[dict, dict | None]]:
    """(head, summary) per entry, in entry order: every run goes to ``runner`` in one
    batch; an entry without a run (its head is already the row, e.g. a missing
    controller) has summary None."""
    summaries = iter(runner([job for _, job in entries if job is not None]))
    return [(head, None if job is None else next(summaries)) for head, job in entries]


def _checked_rows(runner: Runner, entries: list[tuple[dict, StudyRun | None]],
                  extra: Callable[[dict], dict] | None = None) -> list[dict]:
    """:func:`_rows_of` the entries run by ``runner`` (:func:`_run_in_order`)."""
    return _rows_of(_run_in_order(runner, entries), extra)


def _rows_of(done: list[tuple[dict, dict | None]],
             extra: Callable[[dict], dict] | None = None) -> list[dict]:
    """One row per (head, summary), in order: the head, then the run's metrics
    (:func:`_row`), its halved-step columns and ``extra(summary)``; or the head and the
    run's error; or the head alone for an entry without a run."""
    rows = []
    for head, summary in done:
        if summary is None:
            rows.append(head)
        elif "error" in summary:
            rows.append({**head, "error": summary["error"]})
        else:
            rows.append(_row(summary, **head, **(extra(summary) if extra else {}),
                             **_convergence(summary)))
    return rows


def run_delta_h(config: StudyConfig, sim: SimulateConfig, controller: Controller,
                runner: Runner | None = None) -> StudyResult:
    """Peak tracking error of case ii and the inverse's cost per sample, per Delta-H.

    The cost is measured by the run itself (on a run-engine worker, with its one BLAS
    thread), on the run's own command signal M_0 + u.
    """
    s = config.delta_h
    cfg = _unchecked(sim)
    model = HomogenizedEnergyModel(cfg.inverse_material or cfg.material, cfg.quadrature)
    variants = [("algorithm1", step) for step in s.field_steps]
    if s.include_exact:
        variants.append(("exact", float("nan")))
    jobs = []
    for inverse, step in variants:
        loop = {"inverse": inverse}
        if inverse == "algorithm1":
            loop["inverse_field_step"] = float(step)
        jobs.append(({"inverse": inverse, "field_step_A_per_m": step},
                     StudyRun(_with(cfg, loop=loop), "case-ii", controller,
                              inverse_cost=(inverse, float(step), s.timing_repeats))))
    rows = []
    for (head, _), out in zip(jobs, (runner or in_process_runner())([j for _, j in jobs]),
                              strict=True):
        if "error" in out:
            raise SimulationError(f"delta-h {head}: {out['error']}")
        rows.append(_row(out, **head, inverse_us_per_sample=out["inverse_us_per_sample"],
                         inverse_us_spread=out["inverse_us_spread"],
                         timing_repeats=out["timing_repeats"],
                         evaluations_per_sample=out["evaluations_per_sample"],
                         inverse_max_abs_error_A_per_m=out["inverse_max_abs_error_A_per_m"],
                         loop_realtime_factor=out["realtime_factor"]))
    return StudyResult("delta-h", rows, {"control_rate_hz": cfg.loop.control_rate,
                                         "jump_bound_A_per_m": model.max_jump})


def run_bias(config: StudyConfig, sim: SimulateConfig, controllers: dict[str, Controller],
             runner: Runner | None = None) -> StudyResult:
    """Cases at each bias field H_0; ``controllers`` maps the design ('ii', 'iii') to K.

    Each run carries the halved-step check and, where it is not converged, the
    ensemble (no no-tone re-run, no settled metric).
    """
    s = config.bias
    jobs: list[tuple[dict, StudyRun | None]] = []
    for h0 in s.bias_fields:
        cfg = _with(sim, loop={"bias_field": float(h0)}, checks={"no_tone": False,
                                                                  "settled": False})
        for case in s.cases:
            design = s.case_iii_design if case == "case-iii" else "ii"
            head = {"case": case, "bias_field_A_per_m": float(h0)}
            if design not in controllers:
                jobs.append(({**head, "error": f"no case {design} controller"}, None))
                continue
            jobs.append(({"case": case, "design": design, "bias_field_A_per_m": float(h0)},
                         StudyRun(cfg, case, controllers[design])))
    rows = _checked_rows(runner or in_process_runner(), jobs, lambda out: {
        "bias_magnetization_A_per_m": out["bias_magnetization_A_per_m"],
        "scale_factor": out["scale_factor"],
        "max_coil_field_A_per_m": out["max_coil_field_A_per_m"]})
    return StudyResult("bias", rows, {"bias_fields_A_per_m": list(s.bias_fields),
                                      "default_bias_field_A_per_m": sim.loop.bias_field})


#: The halved-step columns of the stroke and scale-factor study rows.
_CONVERGENCE_COLS = ("halved_step_change", "converged", "convergence_measured",
                     "convergence_threshold", "roundoff_change", "convergence_probes")


def _result_row(result: ClosedLoopResult, kind: str, **extra: object) -> dict:
    """:func:`_row` of a run made here (the discrepancy study's ways and probes)."""
    return _row(jsonable(simulation_summary(result, result.case, kind, "in process")),
                **extra)


def _convergence(summary: dict) -> dict:
    """The halved-step columns of a run's summary, where the check ran."""
    if summary.get("converged") is None:
        return {}
    return {k: summary.get(k) for k in _CONVERGENCE_COLS}


def _without_no_tone(sim: SimulateConfig) -> SimulateConfig:
    """``sim`` with the no-tone re-run off: no study row reads its peak.

    The halved-step check, the settled run and the ensemble (for a run that is not
    converged) stay as ``sim.checks`` sets them, so no row states a one-member verdict
    for a non-converged run.
    """
    return _with(sim, checks={"no_tone": False})


def run_stroke(config: StudyConfig, sim: SimulateConfig,
               controllers: dict[tuple[str, str], Controller],
               runner: Runner | None = None) -> StudyResult:
    """Every case and kind under each stroke reading; ``controllers``: (kind, design) -> K.

    Each run carries the halved-step check, and each row the reading's largest |r|
    and the 60 Hz tone's share of it (the paper: "a 5 % noise to data ratio").
    """
    jobs: list[tuple[dict, StudyRun | None]] = []
    for reading, values in config.stroke.readings.items():
        ref = {"stroke": float(values["stroke"]), "hold_position": float(values["hold_position"])}
        cfg = _with(_without_no_tone(sim), reference=ref)
        head = {"reading": reading, "stroke_m": ref["stroke"],
                "hold_position_m": ref["hold_position"],
                "max_abs_r_m": cfg.reference.magnitude,
                "noise_to_magnitude": sim.noise.amplitude / cfg.reference.magnitude}
        for kind in KINDS:
            for case in CASES:
                design = DESIGN_FOR_CASE[case]
                row = {**head, "case": case, "controller": kind, "design": design}
                ctrl = controllers.get((kind, design))
                if ctrl is None:
                    jobs.append(({**row, "error": f"no {kind} case {design} controller"},
                                 None))
                    continue
                jobs.append((row, StudyRun(cfg, case, ctrl)))
    rows = _checked_rows(runner or in_process_runner(), jobs)
    ok = [r for r in rows if "error" not in r]
    summary = {f"passing_{name}": sum(r["verdict"] == PASS for r in ok if r["reading"] == name)
               for name in config.stroke.readings}
    summary.update({f"undetermined_{name}": sum(r["verdict"] == UNDETERMINED for r in ok
                                                if r["reading"] == name)
                    for name in config.stroke.readings})
    summary["runs"] = len(rows)
    summary["default_stroke_m"] = sim.reference.stroke
    return StudyResult("stroke", rows, summary)


def run_scale_factor(config: StudyConfig, sim: SimulateConfig,
                     controllers: dict[str, Controller],
                     runner: Runner | None = None) -> StudyResult:
    """Case iii at kappa = factor x the nominal kappa; ``controllers``: kind -> K.

    The bias point, the reference and the design stay as in ``sim``; each run
    carries the halved-step check.
    """
    s = config.scale_factor
    # kappa depends on the model, the bias point and the reference only: one for all kinds
    base_kappa = nominal_scale_factor(sim) if controllers else math.nan
    nominal = {kind: base_kappa for kind in controllers}
    quiet = _without_no_tone(sim)
    jobs = []
    for kind, ctrl in controllers.items():
        for factor in s.factors:
            kappa = float(factor) * base_kappa
            jobs.append(({"case": s.case, "controller": kind, "factor": float(factor),
                          "scale_factor": kappa},
                         StudyRun(_with(quiet, loop={"scale_factor": kappa}), s.case, ctrl)))
    rows = _checked_rows(runner or in_process_runner(), jobs)
    summary = {f"nominal_scale_factor_{k}": v for k, v in nominal.items()}
    summary["nominal_scale_factor"] = next(iter(nominal.values()), math.nan)
    summary["bias_field_A_per_m"] = sim.loop.bias_field
    summary["factors"] = list(s.factors)
    return StudyResult("scale-factor", rows, summary)


#: The three ways of ``discrepancy``: (rod model, inverse model) and what each stands for.
DISCREPANCY_WAYS = (
    ("extended", "base", "trusting the base model"),
    ("extended", "extended", "after the extension"),
    ("base", "base", "what the base model promises"),
)


def discrepancy_frequencies(config: StudyConfig, sim: SimulateConfig,
                            extended: DynamicLoss) -> list[float]:
    """Stroke frequencies [Hz] the discrepancy study runs: the config's, and the 50 Hz
    stroke where asked or (``auto``) where the extension is rate dependent."""
    d = config.discrepancy
    high = d.high_frequency == "always" or (d.high_frequency == "auto" and extended.active)
    freqs = [sim.reference.stroke_frequency]
    if high and config.speed.stroke_frequency != freqs[0]:
        freqs.append(config.speed.stroke_frequency)
    return freqs


def run_discrepancy(config: StudyConfig, sim: SimulateConfig,
                    models: dict[str, tuple[HEMParameters, DynamicLoss]],
                    controllers: dict[tuple[float, str, str], Controller],
                    cause: str, dropped: tuple[str, ...] = ()) -> StudyResult:
    """The milling cases three ways (:data:`DISCREPANCY_WAYS`), for H2 and H-infinity.

    ``models`` maps ``base`` and ``extended`` (and, optionally, ``extended-static``:
    the extended fit without its dynamic field, run as rod and inverse to split
    peak(after) - peak(promised) into the static refit and what the compensation
    leaves, ``static_refit_um`` and ``dynamic_residual_um``) to (static parameters,
    dynamic field);
    ``controllers`` maps (stroke frequency, kind, design) to the controller run there.
    Each run is one plain simulation of ``sim`` (no halved-step or ensemble checks: the
    three ways differ only in the models, so they share every numerical error).  Per
    (frequency, case, controller) group: ``extra_um`` = peak(trusting) - peak(promised),
    the error the discrepancy causes; ``removed_um`` = peak(trusting) - peak(after), the
    part the extension removes; ``recovered`` = removed / extra where the extra is at
    least ``min_difference``.  The summary's ``recovered`` is total removed over total
    extra of those groups (None when no group has a measurable discrepancy).
    ``dropped`` names the parts of ``cause`` the extended rod leaves out (a sensor delay
    or offset: the loop has no B-H sensor).
    """
    d = config.discrepancy
    speed = config.speed
    rows: list[dict] = []
    runs: dict[str, ClosedLoopResult] = {}
    groups: list[dict] = []
    for freq in discrepancy_frequencies(config, sim, models["extended"][1]):
        cfg = sim if freq == sim.reference.stroke_frequency else _with(
            sim, reference={"stroke_frequency": freq, "milling_start": speed.milling_start,
                            "end_time": speed.end_time})
        for kind in KINDS:
            for case in d.cases:
                ctrl = controllers.get((freq, kind, DESIGN_FOR_CASE[case]))
                head = {"stroke_frequency_hz": freq, "case": case, "controller": kind}
                if ctrl is None:
                    rows.append({**head, "error": "no controller (synthesis failed)"})
                    continue
                peaks = _discrepancy_ways(cfg, case, ctrl, head, models, d.probes, rows, runs)
                if len(peaks) == len(DISCREPANCY_WAYS):
                    group = _discrepancy_group(head, peaks, d.min_difference * 1e6)
                    if "extended-static" in models:
                        group.update(_static_part(cfg, case, ctrl, models["extended-static"],
                                                  group, head, rows))
                    groups.append(group)
    summary = {
        "cause": cause,
        "dropped_from_rod": list(dropped),
        "extended_time_constant_s": models["extended"][1].time_constant,
        "extended_excess_coefficient": models["extended"][1].excess_coefficient,
        "recovered": _recovered([g for g in groups if g["inverse_in_loop"]]),
        "recovered_all_cases": _recovered(groups),
        "measurable_groups": sum(g["measurable"] for g in groups),
        "max_extra_um": max((g["extra_um"] for g in groups), default=math.nan),
        "groups": groups,
        "runs_total": len(rows),
        "note": ("recovered: over the case ii groups, where the inverse filter the "
                 "extension rebuilds is in the loop; case i (v = u) never sees the material, "
                 "and case iii's linear scale factor is the same quasi-static chord for "
                 "either model, so its extra error is the rod's own and "
                 "recovered_all_cases includes it"),
    }
    return StudyResult("discrepancy", rows, summary, runs)


def _discrepancy_ways(cfg: SimulateConfig, case: str, ctrl: Controller, head: dict,
                      models: dict[str, tuple[HEMParameters, DynamicLoss]], probes: int,
                      rows: list[dict], runs: dict[str, ClosedLoopResult]
                      ) -> dict[tuple[str, str], tuple[float, float]]:
    """One (frequency, case, controller) group of :func:`run_discrepancy` run the three
    ways of :data:`DISCREPANCY_WAYS`: each way's row appended to ``rows`` (its error where
    it fails) and its result to ``runs``; returns (plant, inverse) -> (peak, round-off
    spread of the ``probes``) of the ways that ran [um]."""
    freq, kind = head["stroke_frequency_hz"], head["controller"]
    peaks = {}
    for plant, inverse, meaning in DISCREPANCY_WAYS:
        way = dataclasses.replace(
            cfg, material=models[plant][0], dynamic_loss=models[plant][1],
            inverse_material=models[inverse][0],
            inverse_dynamic_loss=models[inverse][1])
        try:
            res = run_simulation(way, case, ctrl)
        except SimulationError as exc:
            rows.append({**head, "plant": plant, "inverse": inverse,
                         "error": str(exc)})
            continue
        probe = probe_peaks(way, case, ctrl, probes) if probes else []
        spread = (float(np.ptp([res.metrics.max_error_um, *probe]))
                  if probe else 0.0)
        rows.append(_result_row(res, kind, **head, plant=plant, inverse=inverse,
                                meaning=meaning, roundoff_spread_um=spread))
        peaks[(plant, inverse)] = (res.metrics.max_error_um, spread)
        runs[f"{freq:g}Hz-{case}-{kind}-{plant}-{inverse}"] = res
    return peaks


def _static_part(cfg: SimulateConfig, case: str, ctrl: Controller,
                 model: tuple[HEMParameters, DynamicLoss], group: dict, head: dict,
                 rows: list[dict]) -> dict:
    """The extended fit's static part as rod and inverse: what is left of
    peak(after) - peak(promised) once the dynamic field is out of the picture is the
    static refit (the extended fit moves the static parameters too), not the
    compensation [um]."""
    way = dataclasses.replace(cfg, material=model[0], dynamic_loss=model[1],
                              inverse_material=model[0], inverse_dynamic_loss=model[1])
    try:
        res = run_simulation(way, case, ctrl)
    except SimulationError as exc:
        rows.append({**head, "plant": "extended-static", "inverse": "extended-static",
                     "error": str(exc)})
        return {}
    rows.append(_result_row(res, ctrl.kind, **head, plant="extended-static",
                            inverse="extended-static",
                            meaning="the extended fit without its dynamic field"))
    peak = res.metrics.max_error_um
    return {"extended_static_max_error_um": peak,
            "dynamic_residual_um": group["after_max_error_um"] - peak,
            "static_refit_um": peak - group["promised_max_error_um"]}


def _recovered(groups: list[dict]) -> float | None:
    """Total removed over total extra peak error of the measurable ``groups`` [1]."""
    measurable = [g for g in groups if g["measurable"]]
    extra = sum(g["extra_um"] for g in measurable)
    return sum(g["removed_um"] for g in measurable) / extra if measurable else None


def _discrepancy_group(head: dict, peaks: dict, floor_um: float) -> dict:
    """One (frequency, case, controller) group of the discrepancy study [um]."""
    trust, after, promise = (peaks[(p, i)][0] for p, i, _ in DISCREPANCY_WAYS)
    spread = max(peaks[k][1] for k in peaks)
    extra, removed = trust - promise, trust - after
    threshold = max(floor_um, 2.0 * spread)
    return {**head, "trusting_max_error_um": trust, "after_max_error_um": after,
            "promised_max_error_um": promise, "extra_um": extra, "removed_um": removed,
            "roundoff_spread_um": spread, "measurable": bool(extra >= threshold),
            "recovered": removed / extra if extra >= threshold else None,
            "inverse_in_loop": head["case"] == "case-ii"}


def run_round_trip(config: StudyConfig, sim: SimulateConfig, fitted: HEMParameters,
                   fit_quadrature: QuadratureSettings, intervals: dict[str, tuple[float, float]],
                   truth: HEMParameters, controllers: dict[tuple[str, str], Controller],
                   runner: Runner | None = None) -> StudyResult:
    """The loop with the fitted model and with the known set, and the fit's uncertainty.

    Propagation: each quantity q of ``round_trip.quantities`` is moved, alone, to
    both ends of its 95 % interval (the others at the estimate; the fitted model's
    parameters rebuilt by :func:`hem_observable_parameters` in the fit's quadrature,
    so the loop sees the model the fit would have reported there), and
    Delta_q = max |peak(end) - peak(fit)| (an end at the bound 0 is taken at 1e-6 of
    the estimate).  ``uncertainty_um`` = sqrt(sum Delta_q^2)
    is the linearized 95 % half-width of the peak (independent quantities: the fit's
    observable coordinates are chosen to be nearly uncorrelated); ``worst_case_um`` =
    sum Delta_q bounds it whatever the correlations.  A group is ``consistent`` when
    |peak(fit) - peak(truth)| <= uncertainty_um.  The rod and the inverse are the
    same model in every run (no mismatch), as a user who fits their own rod has it.
    """
    rt = config.round_trip
    movable = [q for q in rt.quantities if q in intervals]
    jobs, plan = _round_trip_plan(rt, sim, fitted, fit_quadrature, intervals, truth,
                                  controllers)
    outs = (runner or in_process_runner())([j for _, j in jobs])
    for (head, _), out in zip(jobs, outs, strict=True):
        if "error" in out:
            raise SimulationError(f"round-trip {head}: {out['error']}")
    rows = [_row(out, **head) for (head, _), out in zip(jobs, outs, strict=True)]
    groups = [_round_trip_group(outs, *entry) for entry in plan]
    summary = {
        "consistent_groups": sum(g["consistent"] for g in groups),
        "groups_total": len(groups),
        "max_abs_difference_um": max(abs(g["difference_um"]) for g in groups),
        "propagated": movable,
        "not_propagated": [q for q in rt.quantities if q not in intervals],
        "groups": groups,
        "runs_total": len(rows),
    }
    return StudyResult("round-trip", rows, summary)


def _round_trip_plan(rt: RoundTripStudy, sim: SimulateConfig, fitted: HEMParameters,
                     fit_quadrature: QuadratureSettings,
                     intervals: dict[str, tuple[float, float]], truth: HEMParameters,
                     controllers: dict[tuple[str, str], Controller]
                     ) -> tuple[list[tuple[dict, StudyRun]], list[tuple]]:
    """The runs of :func:`run_round_trip` as (row head, run), and its plan: per kind and
    case (head, truth run, fit run, {q: (lower-end run, upper-end run)}) by run index."""
    estimate = hem_observables(fitted, fit_quadrature)
    movable = [q for q in rt.quantities if q in intervals]
    jobs: list[tuple[dict, StudyRun]] = []

    def job(params: HEMParameters, ctrl: Controller, head: dict, **labels: str) -> int:
        way = _unchecked(dataclasses.replace(sim, material=params, inverse_material=None))
        jobs.append(({**head, **labels}, StudyRun(way, str(head["case"]), ctrl)))
        return len(jobs) - 1

    plan = []  # (head, truth run, fit run, {q: (lower run, upper run)})
    for kind in KINDS:
        for case in rt.cases:
            ctrl = controllers[(kind, DESIGN_FOR_CASE[case])]
            head = {"case": case, "controller": kind}
            i_truth = job(truth, ctrl, head, model="truth", quantity="", end="")
            i_fit = job(fitted, ctrl, head, model="fit", quantity="", end="")
            ends: dict[str, list[int]] = {}
            for q in movable:
                for end, value in zip(("lower", "upper"), intervals[q], strict=True):
                    # an interval that reaches the physical bound 0 (every observable is
                    # positive) is evaluated just inside it
                    value = float(value) if value > 0 else 1e-6 * estimate[q]
                    moved = hem_observable_parameters(fitted, {**estimate, q: value},
                                                      fit_quadrature)
                    ends.setdefault(q, []).append(job(moved, ctrl, head,
                                                      model="fit-interval-end", quantity=q,
                                                      end=end))
            plan.append((head, i_truth, i_fit, ends))
    return jobs, plan


def _round_trip_group(outs: list[dict], head: dict, i_truth: int, i_fit: int,
                      ends: dict[str, list[int]]) -> dict:
    """One kind and case of :func:`run_round_trip`: the truth's and the fit's peaks, their
    difference and the fit's propagated uncertainty (``delta_<q>_um`` per quantity) [um]."""
    p_truth, p_fit = _num(outs[i_truth]["max_error_um"]), _num(outs[i_fit]["max_error_um"])
    deltas = {q: max(abs(_num(outs[i]["max_error_um"]) - p_fit) for i in idx)
              for q, idx in ends.items()}
    unc = math.sqrt(sum(d * d for d in deltas.values()))
    diff = p_fit - p_truth
    return {**head, "truth_max_error_um": p_truth, "fit_max_error_um": p_fit,
            "difference_um": diff, "uncertainty_um": unc,
            "worst_case_um": sum(deltas.values()),
            "consistent": bool(abs(diff) <= unc),
            **{f"delta_{q}_um": d for q, d in deltas.items()}}


def robust_candidates(study: RobustStudy) -> list[dict[str, float]]:
    """The candidates' varied weights: {} (the config itself), then seeded log-uniform
    draws of every key of ``study.ranges``."""
    rng = np.random.default_rng(study.seed)
    out: list[dict[str, float]] = [{}]
    for _ in range(study.candidates - 1):
        out.append({k: float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
                    for k, (lo, hi) in study.ranges.items()})
    return out




def design_summary(config: StudyConfig, sim: SimulateConfig, controller: Controller
                   ) -> dict:
    """One design of ``study robust``: its nominal case i and ii peaks and its mismatch
    distribution over ``config.mismatch`` (draws and all) [um, 1]."""
    nominal = {case: run_simulation(sim, case, controller).metrics.max_error_um
               for case in ("case-i", "case-ii")}
    s = run_mismatch(config, sim, controller).summary
    return {"nominal_case_i_um": nominal["case-i"], "nominal_case_ii_um": nominal["case-ii"],
            "fraction_meeting_tolerance": s["fraction_meeting_tolerance"],
            "median_max_error_um": s["median_max_error_um"],
            "p95_max_error_um": s["p95_max_error_um"],
            "worst_max_error_um": s["worst_max_error_um"], "draws": s["draws"]}


@dataclass(frozen=True)
class DesignRun:
    """One design of ``study robust``, a :class:`~hystctl.runtime.Job`: synthesize from
    ``synth`` (case ii's weighting, ``structure``), then :func:`design_summary`.

    Attributes
    ----------
    synth : SynthConfig
        The candidate's synthesis config [-].
    kind : str
        Controller kind [-].
    structure : str
        Controller structure [-].
    study : StudyConfig
        Its ``mismatch`` section holds the draws [-].
    sim : SimulateConfig
        The loop [-].
    """

    synth: Any
    kind: str
    structure: str
    study: StudyConfig
    sim: SimulateConfig

    def execute(self) -> dict:
        from hystctl.experiments.synth import run_synth

        ctrl = run_synth(self.synth, self.kind, "ii",
                         structure=self.structure).synthesis.controller
        return design_summary(self.study, self.sim, ctrl)


def _robust_designs(r: RobustStudy, synth_config: Any,
                    vary_key: Callable[[Any, str, float], Any],
                    candidates: list[dict[str, float]], mm: StudyConfig,
                    sim: SimulateConfig) -> tuple[list[DesignRun], list[dict]]:
    """Stage 1 of :func:`run_robust`: one design per candidate and kind, with its row
    head (candidate, controller, the varied weights)."""
    designs, heads = [], []
    for i, values in enumerate(candidates):
        synth = synth_config
        for key, value in values.items():
            synth = vary_key(synth, key, value)
        for kind in KINDS:
            designs.append(DesignRun(synth, kind, r.structure, mm, sim))
            heads.append({"candidate": i, "controller": kind, **values})
    return designs, heads


def _robust_rows(heads: list[dict], summaries: list[dict]
                 ) -> tuple[list[dict], dict[int, dict[str, dict]]]:
    """Stage 2 of :func:`run_robust`: a row per design (its error where its synthesis
    failed) and the successful rows by candidate and kind."""
    rows: list[dict] = []
    by_candidate: dict[int, dict[str, dict]] = {}
    for head, summary in zip(heads, summaries, strict=True):
        if "error" in summary:
            rows.append({**head, "error": str(summary["error"])[:200]})
            continue
        row = {**head, **summary}
        rows.append(row)
        by_candidate.setdefault(head["candidate"], {})[head["controller"]] = row
    return rows, by_candidate


def _robust_summary(r: RobustStudy, candidates: list[dict[str, float]],
                    by_candidate: dict[int, dict[str, dict]], tol: float) -> dict[str, Any]:
    """Stage 3 of :func:`run_robust`: the admissible candidates (both kinds: nominal case
    i at most 1 um, case ii within ``tol`` [um]), the best by its smaller fraction, and the
    baseline's fractions."""
    scored = []
    for i, kinds in by_candidate.items():
        if len(kinds) < 2:
            continue
        ok = all(k["nominal_case_i_um"] <= 1.0 and k["nominal_case_ii_um"] <= tol
                 for k in kinds.values())
        scored.append((ok, min(k["fraction_meeting_tolerance"] for k in kinds.values()), i))
    admissible = [x for x in scored if x[0]]
    best = max(admissible, key=lambda x: (x[1], -x[2]), default=None)
    summary: dict[str, Any] = {
        "candidates": r.candidates, "draws": r.draws, "structure": r.structure,
        "seed": r.seed, "varied": ", ".join(r.ranges),
        "admissible_candidates": len(admissible),
        "best": None if best is None else best[2],
        "best_fraction_min": None if best is None else best[1],
        "baseline_fraction_h2": by_candidate.get(0, {}).get("h2", {}).get(
            "fraction_meeting_tolerance"),
        "baseline_fraction_hinf": by_candidate.get(0, {}).get("hinf", {}).get(
            "fraction_meeting_tolerance"),
    }
    if best is not None:
        for kind, row in by_candidate[best[2]].items():
            summary[f"best_fraction_{kind}"] = row["fraction_meeting_tolerance"]
            summary[f"best_nominal_case_i_{kind}_um"] = row["nominal_case_i_um"]
            summary[f"best_nominal_case_ii_{kind}_um"] = row["nominal_case_ii_um"]
        summary["best_weights"] = dict(candidates[best[2]])
    return summary


def run_robust(config: StudyConfig, sim: SimulateConfig, synth_config: Any,
               vary_key: Callable[[Any, str, float], Any], runner: Runner | None = None
               ) -> StudyResult:
    """The weight search: per candidate and controller kind, the nominal case i and ii
    peaks and the fraction of mismatch draws within the tolerance.

    ``synth_config`` is the base synthesis config and ``vary_key(config, key, value)``
    sets one dotted key of it; ``runner`` runs the designs (:class:`DesignRun` jobs;
    default here, one after another; a failed synthesis comes back as ``{"error": ...}``
    and its row says so).  A candidate is ``admissible``
    when its nominal case i peak is at most 1 um (the paper's "about 1 um") and case ii
    is within the tolerance, for both kinds.  The summary names the admissible
    candidate with the largest smaller-of-the-two fractions (``best``).
    """
    r = config.robust
    mm = dataclasses.replace(config, mismatch=dataclasses.replace(config.mismatch,
                                                                  draws=r.draws))
    tol = sim.loop.tolerance * 1e6
    candidates = robust_candidates(r)
    designs, heads = _robust_designs(r, synth_config, vary_key, candidates, mm, sim)
    rows, by_candidate = _robust_rows(heads, (runner or in_process())(designs))
    summary = _robust_summary(r, candidates, by_candidate, tol)
    return StudyResult("robust", rows, summary, {})
