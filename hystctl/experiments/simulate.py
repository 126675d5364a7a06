"""Orchestration of one closed-loop milling simulation (Section 4).

:func:`run_simulation` builds the rod model, the transducer (21) and the
reference from a :class:`SimulateConfig`, and runs
:func:`hystctl.simulation.closed_loop.simulate` with a synthesized controller.
Case i uses the case ii design and case iii its own design (Section 4: each
design is optimized for its disturbance).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from hystctl.control.controller import KINDS, Controller
from hystctl.errors import ConfigError, SimulationError
from hystctl.models.hem import HomogenizedEnergyModel
from hystctl.models.parameters import TERFENOL_D, HEMParameters, QuadratureSettings
from hystctl.simulation.closed_loop import (
    CASES,
    ClosedLoopResult,
    LoopSettings,
    SensorNoise,
    StateSpace,
    StepConvergence,
    loop_scale_factor,
    simulate,
    step_convergence,
)
from hystctl.simulation.reference import ReferenceTrajectory
from hystctl.transducer import TransducerParameters

#: The synthesis design ("ii" or "iii" weights) each simulation case uses.
DESIGN_FOR_CASE = {"case-i": "ii", "case-ii": "ii", "case-iii": "iii"}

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
        peak error (the issue's convergence criterion) [-].
    convergence_threshold : float
        Largest relative change of the peak counted as converged; the issue's 5 % [1].
    no_tone : bool
        Re-run without the sensor tone (noise.amplitude = 0) and store its milling peak,
        which separates the tone-driven part of the error [-].
    """

    halved_step: bool = True
    convergence_threshold: float = 0.05
    no_tone: bool = True

    def __post_init__(self) -> None:
        if not 0.0 < self.convergence_threshold < 1.0:
            raise ConfigError(f"checks.convergence_threshold = {self.convergence_threshold!r} "
                              "must be in (0, 1), e.g. 0.05")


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
    """

    reference: ReferenceTrajectory = field(default_factory=ReferenceTrajectory)
    noise: SensorNoise = field(default_factory=SensorNoise)
    loop: LoopSettings = field(default_factory=LoopSettings)
    material: HEMParameters = TERFENOL_D
    inverse_material: HEMParameters | None = None
    quadrature: QuadratureSettings = field(
        default_factory=lambda: QuadratureSettings(coercive_points=64, interaction_points=64))
    transducer: TransducerParameters = field(default_factory=TransducerParameters)
    controllers: ControllerSource = field(default_factory=ControllerSource)
    checks: RunChecks = field(default_factory=RunChecks)


def check_case(case: str) -> str:
    """Return ``case`` or raise a one-line SimulationError naming the valid cases."""
    if case not in CASES:
        raise SimulationError(f"unknown case {case!r}; use one of {', '.join(CASES)}")
    return case


def check_kind(kind: str) -> str:
    """Return the controller ``kind`` or raise a one-line SimulationError."""
    if kind not in KINDS:
        raise SimulationError(
            f"unknown controller kind {kind!r}; use --controller {' or '.join(KINDS)}"
        )
    return kind


def run_simulation(
    config: SimulateConfig,
    case: str,
    controller: Controller,
    *,
    material: HEMParameters | None = None,
) -> ClosedLoopResult:
    """Run the milling loop for ``case`` with ``controller``.

    Parameters
    ----------
    config : SimulateConfig
        All settings.
    case : str
        ``case-i``, ``case-ii`` or ``case-iii``.
    controller : Controller
        K: e [m] -> u [A/m] from ``hystctl synth``.
    material : HEMParameters, optional
        Overrides ``config.material`` for the rod (the Monte Carlo of
        ``hystctl study`` perturbs it); the inverse keeps ``config.inverse_material``
        or the nominal ``config.material``.
    """
    check_case(case)
    plant, nominal = _plant_and_inverse_model(config)
    rod_params = material or config.material
    rod = (nominal if rod_params == (config.inverse_material or config.material)
           else HomogenizedEnergyModel(rod_params, config.quadrature))
    return simulate(case, controller, plant, rod, config.reference, config.noise, config.loop,
                    inverse_model=nominal)


def _plant_and_inverse_model(config: SimulateConfig
                             ) -> tuple[StateSpace, HomogenizedEnergyModel]:
    """The transducer (21) and the nominal model the inverse and kappa are built from."""
    return (StateSpace(*config.transducer.state_space()),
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
            "halved_step_rate_hz": conv.halved_step_rate,
            "halved_step_max_error_um": conv.halved_step_max_error_um,
            "convergence_threshold": conv.threshold, "convergence_note": conv.note}


def run_checked_simulation(config: SimulateConfig, case: str,
                           controller: Controller) -> ClosedLoopResult:
    """:func:`run_simulation` plus the checks of ``config.checks``, attached to the result.

    The no-tone run is the same run with ``noise.amplitude = 0``; its milling peak goes
    into ``result.diagnostics.no_tone_max_error_um``.
    The halved-step run uses twice ``loop.control_rate`` and everything else
    unchanged; if it cannot run (refused rate, unstable) the convergence is
    recorded as not measured, never as converged.
    """
    result = run_simulation(config, case, controller)
    if config.checks.no_tone and result.diagnostics is not None:
        quiet = dataclasses.replace(
            config, noise=dataclasses.replace(config.noise, amplitude=0.0))
        peak = run_simulation(quiet, case, controller).metrics.max_error_um
        result = dataclasses.replace(result, diagnostics=dataclasses.replace(
            result.diagnostics, no_tone_max_error_um=peak))
    if not config.checks.halved_step:
        return result
    fine_rate = 2.0 * config.loop.control_rate
    fine_cfg = dataclasses.replace(
        config, loop=dataclasses.replace(config.loop, control_rate=fine_rate))
    note = ""
    try:
        fine = run_simulation(fine_cfg, case, controller)
        fine_peak = fine.metrics.max_error_um
        if fine.unstable:
            note = f"the {fine_rate:g} Hz run went unstable"
    except SimulationError as exc:
        fine_peak, note = float("nan"), f"the {fine_rate:g} Hz run was refused: {exc}"
    if result.unstable:
        note = "the run itself went unstable"
    conv = step_convergence(config.loop.control_rate, result.metrics.max_error_um, fine_peak,
                            config.checks.convergence_threshold, note)
    return dataclasses.replace(result, convergence=conv)
