"""Orchestration of one closed-loop milling simulation (Section 4).

:func:`run_simulation` builds the rod model, the transducer (21) and the
reference from a :class:`SimulateConfig`, and runs
:func:`hystctl.simulation.closed_loop.simulate` with a synthesized controller.
Case i uses the case ii design and case iii its own design (Section 4: each
design is optimized for its disturbance).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from hystctl import names
from hystctl.control.controller import Controller
from hystctl.control.plant import plant_system
from hystctl.control.statespace import StateSpace
from hystctl.errors import ConfigError, SimulationError
from hystctl.models.extensions import DynamicLoss
from hystctl.models.hem import HomogenizedEnergyModel
from hystctl.models.parameters import TERFENOL_D, HEMParameters, QuadratureSettings
from hystctl.simulation.closed_loop import (
    ClosedLoopResult,
    LoopSettings,
    SensorNoise,
    StepConvergence,
    loop_scale_factor,
    roundoff_spread,
    simulate,
    step_convergence,
)
from hystctl.simulation.ensemble import Ensemble, MemberSetup, member_setups
from hystctl.simulation.reference import ReferenceTrajectory
from hystctl.simulation.settled import SettledMetrics, settle
from hystctl.transducer import TransducerParameters

#: When ``hystctl simulate`` runs the ensemble (``checks.ensemble``).
ENSEMBLE_MODES = ("auto", "always", "never")

#: The synthesis design ("ii" or "iii" weights) each simulation case uses.
DESIGN_FOR_CASE = names.DESIGN_FOR_CASE

#: The paper's published milling-phase error per (case, controller kind): text and
#: the upper bound in um used for the comparison, with the figure it comes from.  Case i
#: H2 is compared with the "magnitude of 1 um after 2.5 seconds" of Fig. 15, not with the
#: 2 um tolerance it also meets.
PAPER_RESULTS = {
    ("case-i", "h2"): ("~1 um after 2.5 s, within 2 um (Fig. 15)", 1.0),
    ("case-i", "hinf"): ("within 1 um while milling (Fig. 20)", 1.0),
    ("case-ii", "h2"): ("under 2 um (Fig. 16)", 2.0),
    ("case-ii", "hinf"): ("under 2 um (Fig. 21)", 2.0),
    ("case-iii", "h2"): ("6-7 um at the apogee, 3-4 um near zero field: fails (Fig. 19)", 7.0),
    ("case-iii", "hinf"): ("6-7 um at the apogee: fails (Fig. 23)", 7.0),
}


@dataclass(frozen=True)
class ControllerSource:
    """Where ``hystctl simulate`` finds (or how it makes) the controller.

    Attributes
    ----------
    results_dir : str
        Folder holding ``synth-<kind>-<design>.h5`` written by ``hystctl synth`` [-].
    synth_config : str
        Synthesis config used when no result file exists [-].
    """

    results_dir: str = "results"
    synth_config: str = "configs/synth.yaml"


@dataclass(frozen=True)
class RunChecks:
    """Checks ``hystctl simulate`` runs beside each result (config section ``checks``).

    Attributes
    ----------
    halved_step : bool
        Re-run at twice ``loop.control_rate`` and store the change of the milling
        peak error (the convergence criterion) [-].
    convergence_threshold : float
        Largest relative change of the peak counted as converged, e.g. 5 % [1].
    convergence_probes : int
        Round-off probes per rate of the halved-step check: the run and its halved-step
        run again from round-off-perturbed initial states (``ensemble_perturbation``);
        converged also needs their peaks within the threshold of the unperturbed ones, so
        a chaotic run whose two steps agree by chance is not called converged (0: off) [-].
    no_tone : bool
        Re-run without the sensor tone (noise.amplitude = 0) and store its milling peak,
        which separates the tone-driven part of the error [-].
    settled : bool
        Also run the milling phase to its periodic steady state and store the settled
        peak and RMS beside the windowed ones (:mod:`hystctl.simulation.settled`); with
        ``no_tone`` the no-tone run is settled too [-].
    settle_tolerance : float
        Relative spread (max - min) / max of the per-period peaks, from the settled
        period to the cap, counted as settled [1].
    settle_window : int
        Fewest milling periods that settled tail must span (>= 2) [-].
    settle_max_periods : int
        Cap on the milling periods of the long run [-].
    ensemble : str
        ``auto``: run the ensemble (:mod:`hystctl.simulation.ensemble`) when the
        halved-step check does not show the run converged; ``always``; ``never`` [-].
    ensemble_members : int
        Members per control rate, each run at the control rate and at twice it; 16 or
        more resolve the spread [-].
    ensemble_perturbation : float
        Relative size eps of the members' initial-state perturbation, round-off
        level [1].
    """

    halved_step: bool = True
    convergence_threshold: float = 0.05
    convergence_probes: int = 3
    no_tone: bool = True
    settled: bool = True
    settle_tolerance: float = 0.03
    settle_window: int = 10
    settle_max_periods: int = 40
    ensemble: str = "auto"
    ensemble_members: int = 16
    ensemble_perturbation: float = 1.0e-12

    def __post_init__(self) -> None:
        if not 0.0 < self.convergence_threshold < 1.0:
            raise ConfigError(f"checks.convergence_threshold = {self.convergence_threshold!r} "
                              "must be in (0, 1), e.g. 0.05")
        if not 0.0 < self.settle_tolerance < 1.0:
            raise ConfigError(f"checks.settle_tolerance = {self.settle_tolerance!r} must be "
                              "in (0, 1), e.g. 0.03")
        if not 2 <= self.settle_window < self.settle_max_periods:
            raise ConfigError(f"checks.settle_window = {self.settle_window!r} must be >= 2 "
                              f"and below checks.settle_max_periods = "
                              f"{self.settle_max_periods!r}, e.g. 10 and 40")
        if self.convergence_probes < 0:
            raise ConfigError(f"checks.convergence_probes = {self.convergence_probes!r} must "
                              "be >= 0 (0: off), e.g. 3")
        if self.ensemble not in ENSEMBLE_MODES:
            raise ConfigError(f"checks.ensemble = {self.ensemble!r}; use one of "
                              f"{', '.join(ENSEMBLE_MODES)}")
        if self.ensemble_members < 2:
            raise ConfigError(f"checks.ensemble_members = {self.ensemble_members!r} must be "
                              ">= 2 (16 or more resolves the spread)")
        if not 0.0 <= self.ensemble_perturbation < 1e-6:
            raise ConfigError(f"checks.ensemble_perturbation = {self.ensemble_perturbation!r}"
                              " must be a round-off-level relative size in [0, 1e-6), "
                              "e.g. 1e-12")


@dataclass(frozen=True)
class SimulateConfig:
    """Config of ``hystctl simulate``: one section per dataclass.

    Attributes
    ----------
    reference : ReferenceTrajectory
        Figure 1b trajectory [SI].
    noise : SensorNoise
        Sensor noise s (and optional n) [SI].
    loop : LoopSettings
        Control rate, bias point, inverse, scale factor, tolerance [SI].
    material : HEMParameters
        The rod's homogenized energy model; the paper's Section 2.1 set [SI].
    inverse_material : HEMParameters or None
        Parameters the inverse filter and scale factor are built from; None: the
        rod's own (no model mismatch) [SI].
    dynamic_loss : DynamicLoss
        The rod's dynamic field (rate dependence); zero: the quasi-static rod of
        the paper [SI].
    inverse_dynamic_loss : DynamicLoss or None
        The dynamic field the inverse filter compensates; None: the rod's own [SI].
    quadrature : QuadratureSettings
        Quadrature of (14); 64 x 64 relays, so that one relay's jump (~4e3 A/m,
        1 % of the 4e5 A/m stroke in M) is below the inversion error the paper's
        Figure 7 shows; with 32 x 32 single jumps reach 1.3e4 A/m and dominate d [-].
    transducer : TransducerParameters
        Plant (21) coefficients [SI].
    controllers : ControllerSource
        Where the synthesized controllers are [-].
    checks : RunChecks
        The convergence check stored with each ``hystctl simulate`` result [-].

    Examples
    --------
    >>> from dataclasses import replace
    >>> from hystctl import SimulateConfig
    >>> config = SimulateConfig()  # the values of configs/simulate.yaml
    >>> config.loop.control_rate, config.quadrature.coercive_points
    (20000.0, 64)
    >>> exact = replace(config, loop=replace(config.loop, inverse="exact"))
    >>> exact.loop.inverse, exact.loop.inverse_field_step
    ('exact', 50.0)
    """

    reference: ReferenceTrajectory = field(default_factory=ReferenceTrajectory)
    noise: SensorNoise = field(default_factory=SensorNoise)
    loop: LoopSettings = field(default_factory=LoopSettings)
    material: HEMParameters = TERFENOL_D
    inverse_material: HEMParameters | None = None
    dynamic_loss: DynamicLoss = field(default_factory=DynamicLoss)
    inverse_dynamic_loss: DynamicLoss | None = None
    quadrature: QuadratureSettings = field(
        default_factory=lambda: QuadratureSettings(coercive_points=64, interaction_points=64))
    transducer: TransducerParameters = field(default_factory=TransducerParameters)
    controllers: ControllerSource = field(default_factory=ControllerSource)
    checks: RunChecks = field(default_factory=RunChecks)


def check_case(case: str) -> str:
    """Return ``case`` or raise a one-line SimulationError naming the valid cases
    (:func:`hystctl.names.check_case`)."""
    return names.check_case(case)


def check_kind(kind: str) -> str:
    """Return the controller ``kind`` or raise a one-line SimulationError
    (:func:`hystctl.control.controller.check_kind`)."""
    return names.check_kind(kind, SimulationError)


def run_simulation(
    config: SimulateConfig,
    case: str,
    controller: Controller,
    *,
    material: HEMParameters | None = None,
    initial_state: np.ndarray | None = None,
) -> ClosedLoopResult:
    """Run the milling loop for ``case`` with ``controller``.

    Parameters
    ----------
    config : SimulateConfig
        All settings.
    case : str
        ``case-i``, ``case-ii`` or ``case-iii``.
    controller : Controller
        K: e [m] -> u [A/m] from ``hystctl synth``, and its feedforward of the
        reference where its structure has one.
    material : HEMParameters, optional
        Overrides ``config.material`` for the rod (the Monte Carlo of
        ``hystctl study`` perturbs it); the inverse keeps ``config.inverse_material``
        or the nominal ``config.material``.
    initial_state : ndarray, optional
        Plant state (y [m], y' [m/s]) at t = 0; default at rest.

    Returns
    -------
    ClosedLoopResult
        The series r, y, e, u, H, M, d and the milling ``metrics``; without the
        checks of :func:`run_checked_simulation`.

    Examples
    --------
    Case ii with the paper's H2 design, everything from the defaults (those of
    ``configs/simulate.yaml`` and ``configs/synth.yaml``):

    >>> from hystctl import SimulateConfig, SynthConfig, run_simulation, run_synth
    >>> controller = run_synth(SynthConfig(), "h2", "ii").synthesis.controller
    >>> result = run_simulation(SimulateConfig(), "case-ii", controller)
    >>> m = result.metrics
    >>> print(f"milling peak {m.max_error_um:.1f} um, within 2 um: {m.meets_tolerance}")
    milling peak 1.7 um, within 2 um: True
    """
    check_case(case)
    plant, nominal = _plant_and_inverse_model(config)
    rod_params = material or config.material
    rod = (nominal if rod_params == (config.inverse_material or config.material)
           else HomogenizedEnergyModel(rod_params, config.quadrature))
    inverse_dynamics = config.inverse_dynamic_loss or config.dynamic_loss
    ff = controller.feedforward
    # the feedforward structure's plant inverse of r; a 2dof controller's part on r
    # runs in the loop on the same state as its feedback part
    return simulate(case, controller.system, plant, config.dynamic_loss.wrap(rod),
                    config.reference, config.noise, config.loop,
                    inverse_model=inverse_dynamics.wrap(nominal), initial_state=initial_state,
                    feedforward=None if ff is None else functools.partial(ff.signal,
                                                                          config.reference),
                    reference_part=controller.reference, repetitive=controller.repetitive)


def _plant_and_inverse_model(config: SimulateConfig
                             ) -> tuple[StateSpace, HomogenizedEnergyModel]:
    """The transducer (21) and the nominal model the inverse and kappa are built from."""
    return (plant_system(config.transducer),
            HomogenizedEnergyModel(config.inverse_material or config.material,
                                   config.quadrature))


def nominal_scale_factor(config: SimulateConfig) -> float:
    """kappa [1] every run of ``config`` uses, whatever its case and controller.

    The ``scale_factor`` of :func:`run_simulation`'s result, without running the loop.
    """
    plant, nominal = _plant_and_inverse_model(config)
    return loop_scale_factor(plant, nominal, config.reference, config.loop)


def convergence_columns(conv: StepConvergence | None) -> dict[str, object]:
    """Flat keys of a halved-step check (empty when it was not run)."""
    if conv is None:
        return {}
    return {"converged": conv.converged, "convergence_measured": conv.measured,
            "halved_step_change": conv.relative_change,
            "roundoff_change": conv.roundoff_change, "convergence_probes": conv.probes,
            "halved_step_rate_hz": conv.halved_step_rate,
            "halved_step_max_error_um": conv.halved_step_max_error_um,
            "convergence_threshold": conv.threshold, "convergence_note": conv.note}


def run_checked_simulation(config: SimulateConfig, case: str, controller: Controller,
                           initial_state: np.ndarray | None = None) -> ClosedLoopResult:
    """:func:`run_simulation` plus the checks of ``config.checks``, attached to the result.

    The no-tone run is the same run with ``noise.amplitude = 0``; its milling peak goes
    into ``result.diagnostics.no_tone_max_error_um``.
    The halved-step run uses twice ``loop.control_rate`` and everything else
    unchanged; if it cannot run (refused rate, unstable) the convergence is
    recorded as not measured, never as converged.  The settled run extends the
    milling phase to ``checks.settle_max_periods`` periods.  The ensemble runs when
    ``checks.ensemble`` is ``always``, or ``auto`` and the run is stable but not
    shown converged.  ``initial_state`` (plant (y, y') at t = 0, default at rest) is
    used by the run and its halved-step, no-tone and settled re-runs; the ensemble's
    members have their own.  This is what ``hystctl simulate`` computes and stores.

    Parameters
    ----------
    config : SimulateConfig
        All settings, ``config.checks`` the checks.
    case : str
        ``case-i``, ``case-ii`` or ``case-iii``.
    controller : Controller
        K from :func:`hystctl.experiments.synth.run_synth` or
        :func:`hystctl.io.controller.read_controller`.
    initial_state : ndarray, optional
        Plant state (y [m], y' [m/s]) at t = 0; default at rest.

    Returns
    -------
    ClosedLoopResult
        The run, with ``convergence``, ``diagnostics``, ``settled`` and ``ensemble``
        filled in as the checks ran.

    Examples
    --------
    Case ii and its halved-step check (the settled run left out to keep it short):

    >>> from dataclasses import replace
    >>> from hystctl import SimulateConfig, SynthConfig, run_checked_simulation, run_synth
    >>> controller = run_synth(SynthConfig(), "h2", "ii").synthesis.controller
    >>> config = SimulateConfig()
    >>> config = replace(config, checks=replace(config.checks, settled=False))
    >>> result = run_checked_simulation(config, "case-ii", controller)
    >>> conv = result.convergence
    >>> print(f"{conv.halved_step_rate:g} Hz: change under 5 %: "
    ...       f"{conv.relative_change < 0.05}, converged: {conv.converged}")
    40000 Hz: change under 5 %: True, converged: True
    """
    checks = config.checks
    x0 = initial_state
    result = run_simulation(config, case, controller, initial_state=x0)
    if checks.no_tone and result.diagnostics is not None:
        peak = run_simulation(_quiet(config), case, controller,
                              initial_state=x0).metrics.max_error_um
        result = dataclasses.replace(result, diagnostics=dataclasses.replace(
            result.diagnostics, no_tone_max_error_um=peak))
    if checks.halved_step:
        result = dataclasses.replace(result, convergence=_halved_step(config, case, controller,
                                                                      result, x0))
    if checks.settled and not result.unstable:
        result = dataclasses.replace(result, settled=run_settled(config, case, controller, x0))
        if checks.no_tone and result.diagnostics is not None:
            quiet = run_settled(_quiet(config), case, controller, x0)
            result = dataclasses.replace(result, diagnostics=dataclasses.replace(
                result.diagnostics, no_tone_settled_max_error_um=quiet.max_error_um))
    converged = result.convergence is not None and result.convergence.converged
    if checks.ensemble == "always" or (checks.ensemble == "auto" and not converged
                                       and not result.unstable):
        rates = (config.loop.control_rate, 2.0 * config.loop.control_rate)
        result = dataclasses.replace(result, ensemble=run_ensemble(config, case, controller,
                                                                   rates))
    return result


def _quiet(config: SimulateConfig) -> SimulateConfig:
    """``config`` without the sensor tone (noise.amplitude = 0)."""
    return dataclasses.replace(config, noise=dataclasses.replace(config.noise, amplitude=0.0))


def _halved_step(config: SimulateConfig, case: str, controller: Controller,
                 result: ClosedLoopResult, initial_state: np.ndarray | None = None
                 ) -> StepConvergence:
    """The halved-step check of ``result``: the same run at twice the control rate."""
    fine_rate = 2.0 * config.loop.control_rate
    note = ""
    try:
        fine = run_simulation(_at_rate(config, fine_rate), case, controller,
                              initial_state=initial_state)
        fine_peak = fine.metrics.max_error_um
        if fine.unstable:
            note = f"the {fine_rate:g} Hz run went unstable"
    except SimulationError as exc:
        fine_peak, note = float("nan"), f"the {fine_rate:g} Hz run was refused: {exc}"
    if result.unstable:
        note = "the run itself went unstable"
    spread, probes = math.nan, config.checks.convergence_probes
    if probes and not note:
        spread = max(roundoff_spread(peak, probe_peaks(_at_rate(config, rate), case,
                                                         controller, probes))
                     for rate, peak in ((config.loop.control_rate, result.metrics.max_error_um),
                                        (fine_rate, fine_peak)))
    return step_convergence(config.loop.control_rate, result.metrics.max_error_um, fine_peak,
                            config.checks.convergence_threshold, note, spread,
                            probes if not note else 0)


def _member_setups(config: SimulateConfig, n: int) -> list[MemberSetup]:
    """The ensemble's member setups for ``config`` (:func:`member_setups`)."""
    c = config.checks
    plant = plant_system(config.transducer)
    omega_n = float(np.max(np.abs(np.linalg.eigvals(plant.A))))
    return member_setups(n, config.noise.phase, c.ensemble_perturbation, config.noise.seed,
                         config.reference.magnitude, omega_n)


def probe_peaks(config: SimulateConfig, case: str, controller: Controller,
                 probes: int) -> list[float]:
    """Milling peaks from the ensemble members' 1..probes initial states, with the
    run's own tone phase (NaN for a probe that went unstable)."""
    setups = _member_setups(config, probes + 1)[1:]
    return [run_simulation(config, case, controller, initial_state=s.initial_state
                           ).metrics.max_error_um for s in setups]


def _at_rate(config: SimulateConfig, rate: float) -> SimulateConfig:
    return dataclasses.replace(config, loop=dataclasses.replace(config.loop,
                                                                control_rate=float(rate)))


def run_settled(config: SimulateConfig, case: str, controller: Controller,
                initial_state: np.ndarray | None = None) -> SettledMetrics:
    """The run with its milling phase extended to ``checks.settle_max_periods`` periods,
    judged by :func:`hystctl.simulation.settled.settle`.

    One long run is the same as extending the milling phase period by period (the
    loop is causal and the reference periodic); ``periods`` says where it settled.
    """
    c, ref = config.checks, config.reference
    end = ref.milling_start + c.settle_max_periods * ref.period
    long = run_simulation(dataclasses.replace(
        config, reference=dataclasses.replace(ref, end_time=end)), case, controller,
        initial_state=initial_state)
    return settle(long.t, long.e, ref, tolerance=c.settle_tolerance, window=c.settle_window,
                  max_periods=c.settle_max_periods, milling_tolerance_um=long.metrics.tolerance_um,
                  unstable=long.unstable)


def run_ensemble(config: SimulateConfig, case: str, controller: Controller,
                 rates: tuple[float, ...]) -> Ensemble:
    """Members over tone phase and initial-state round-off, at each of ``rates``.

    A rate the loop refuses (SimulationError) is skipped and named in ``note``, which
    leaves the verdict undetermined.
    """
    c = config.checks
    setups = _member_setups(config, c.ensemble_members)
    cols: dict[str, list] = {k: [] for k in ("control_rate", "member", "tone_phase",
                                             "initial_y", "initial_velocity", "max_error_um",
                                             "rms_error_um", "hold_max_error_um",
                                             "meets_tolerance", "unstable")}
    notes = []
    for rate in rates:
        try:
            runs = [(s, run_simulation(dataclasses.replace(
                _at_rate(config, rate), noise=dataclasses.replace(
                    config.noise, phase=s.tone_phase)), case, controller,
                initial_state=s.initial_state)) for s in setups]
        except SimulationError as exc:
            notes.append(f"the {rate:g} Hz members were refused: {exc}")
            continue
        for s, res in runs:
            m = res.metrics
            for key, value in (("control_rate", rate), ("member", s.index),
                               ("tone_phase", s.tone_phase), ("initial_y", s.initial_state[0]),
                               ("initial_velocity", s.initial_state[1]),
                               ("max_error_um", m.max_error_um), ("rms_error_um", m.rms_error_um),
                               ("hold_max_error_um", m.hold_max_error_um),
                               ("meets_tolerance", m.meets_tolerance), ("unstable", m.unstable)):
                cols[key].append(value)
    types = {"meets_tolerance": bool, "unstable": bool, "member": np.int64}
    arrays = {k: np.array(v, dtype=types.get(k, float)) for k, v in cols.items()}
    return Ensemble(**arrays, tolerance_um=config.loop.tolerance * 1e6,
                    relative_perturbation=c.ensemble_perturbation, seed=int(config.noise.seed),
                    note="; ".join(notes))


#: -- the JSON summary of one run (hystctl simulate --json, and each run of a sweep) --
def simulation_summary(result: ClosedLoopResult, case: str, kind: str, source: str
                       ) -> dict[str, Any]:
    """The JSON summary: metrics under their documented names, plus context."""
    m = result.metrics
    paper_text, paper_bound = PAPER_RESULTS[(case, kind)]
    return {
        "case": case,
        "controller": kind,
        "controller_source": source,
        "max_error_um": m.max_error_um,
        "rms_error_um": m.rms_error_um,
        "meets_tolerance": m.meets_tolerance,
        "hold_max_error_um": m.hold_max_error_um,
        "tolerance_um": m.tolerance_um,
        "unstable": m.unstable,
        "stopped_at_s": m.stopped_at,
        "max_abs_d_A_per_m": m.max_abs_d,
        "paper": paper_text,
        "paper_bound_um": paper_bound,
        "control_rate_hz": result.control_rate,
        "bias_field_A_per_m": result.bias_field,
        "bias_magnetization_A_per_m": result.bias_magnetization,
        "scale_factor": result.scale_factor,
        "max_coil_field_A_per_m": (float(np.nanmax(np.abs(result.H)))
                                   if np.any(np.isfinite(result.H)) else math.nan),
        "forward_evaluations_per_sample": result.forward_evaluations / max(result.t.size, 1),
        "realtime_factor": result.realtime_factor,
        **convergence_summary(result.convergence),
        **(asdict(result.diagnostics) if result.diagnostics is not None else {}),
        **settled_summary(result.settled),
        **learning_summary(result.learning),
        **(result.ensemble.summary() if result.ensemble is not None else
           {"ensemble_max_error_um": None, "ensemble_verdict": None}),
        "verdict": result.verdict,
    }


def learning_summary(learning: Any) -> dict[str, Any]:
    """JSON keys of a repetitive part's learning transient; None without one."""
    if learning is None:
        return {"repetitive": False, "periods_to_settle": None}
    return {"repetitive": True, **learning.scalars(),
            "period_max_error_um": [float(x) for x in learning.period_max_error_um]}


def convergence_summary(conv: Any) -> dict[str, Any]:
    """JSON keys of the halved-step check; ``converged`` is None when it was not run."""
    return convergence_columns(conv) or {"converged": None, "halved_step_change": None}


def settled_summary(settled: Any) -> dict[str, Any]:
    """JSON keys of the settled (periodic steady-state) metric; None when not run."""
    if settled is None:
        return {"settled_max_error_um": None, "settled_rms_error_um": None, "settled": None}
    return {"settled_max_error_um": settled.max_error_um,
            "settled_rms_error_um": settled.rms_error_um, "settled": settled.settled,
            "settled_periods": settled.periods, "settle_max_periods": settled.max_periods,
            "settle_tolerance": settled.tolerance,
            "settled_meets_tolerance": settled.meets_tolerance}
