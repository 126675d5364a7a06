"""The study configs: one frozen dataclass per study, the study config and a study's result."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from hystctl.errors import ConfigError
from hystctl.names import DESIGNS
from hystctl.simulation.closed_loop import CASES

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
