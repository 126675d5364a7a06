"""Closed-loop milling simulation of Section 4: plant (21) + homogenized energy model.

Signal flow (Figure 10).  The controller K maps the measured tracking error
e = r - (y + s + n) [m] to u [A/m], a demanded change of magnetization about
the bias.  The actuator turns u into the plant input v [A/m]:

* case i (``case-i``): v = u, a linear input relation, d = 0;
* case ii (``case-ii``): the inverse filter (Algorithm 1 with a large field
  step, or the exact inverse) finds the total field H_0 + H with
  M(H_0 + H) ~= M_0 + u; the forward model (14) gives M; v = M - M_0;
* case iii (``case-iii``): a linear scale factor, H = u / kappa; the forward
  model gives M; v = M - M_0.

In every case d = v - u is the input disturbance of Figure 10.

Bias point (Section 2.3).  The permanent magnet biases the rod to (H_0, M_0)
and (21) is linearized about M_0, so the plant input is M - M_0.  The paper
does not give H_0.  We take the rod from the AC-demagnetized state up to the
bias field H_0 on its initial curve; M_0 is the magnetization there.  The
default H_0 = 0 A/m gives M_0 = 0, the centre of the major loop, and
reproduces the paper's description of Figure 16: the head is at y = 0 with no
coil field and a coil field of about 2e4 A/m brings it to the hold position.
The stroke then runs over the hysteretic, saturating part of the loop that
the paper describes ("errors at the apogee" and "as fields are cycled to
zero").  ``hystctl study`` reports how the result moves with H_0.

Scale factor (case iii).  kappa [1] is the chord slope dM/dH of the biased
loop that the reference cycles: with the nominal model, the exact inverse
finds the fields at which the steady loop reaches M_0 + v_min and M_0 + v_max
(v_min, v_max: the plant inputs whose static response is the reference's
extremes), and kappa = (M_max - M_min) / (H_max - H_min).  Field and
magnetization then have the same scale, as Section 4 asks.

Integration.  The controller runs in discrete time at ``control_rate``
(ZOH equivalent of the continuous design, with e held over a sample); the
inverse and forward model are stepped at that rate, and the plant (21) is
advanced EXACTLY over each sample by the matrix exponential for the
zero-order-held input v.  The simulation refuses (``SimulationError``) a rate
at which the sampled linear loop is unstable although the continuous loop is
stable.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from hystctl.control.repetitive_design import at_rate
from hystctl.control.statespace import (
    StateSpace,
    as_statespace,
    feedback_loop,
    sampled_feedback_loop,
    ss,
    zoh,
)
from hystctl.errors import ConfigError, SimulationError
from hystctl.models import relay_kernels as kern
from hystctl.models.extensions import DynamicLossHEM
from hystctl.models.hem import HomogenizedEnergyModel, RelayState
from hystctl.names import CASES, check_case  # noqa: F401  (CASES re-exported)
from hystctl.simulation import kernels
from hystctl.simulation.learning import judged_start, learning_metrics
from hystctl.simulation.loop_results import (  # noqa: F401  (re-exported)
    ClosedLoopResult,
    ErrorDiagnostics,
    MillingMetrics,
    StepConvergence,
    TrackingTrace,
    error_diagnostics,
    milling_metrics,
    roundoff_spread,
    step_convergence,
)
from hystctl.simulation.reference import ReferenceTrajectory

#: The loop's default control rate [Hz] (``loop.control_rate``): the controller, the
#: inverse and the forward model run at it, and a synthesis checks its design sampled
#: at it (``analysis.sample_rate`` of :mod:`hystctl.experiments.synth`).
CONTROL_RATE = 20_000.0

_CASE_CODE = {"case-i": 0, "case-ii": 1, "case-iii": 2}
INVERSES = ("algorithm1", "exact")


@dataclass(frozen=True)
class SensorNoise:
    """Sensor noise added to the measured tip position (Section 4).

    Attributes
    ----------
    amplitude : float
        Amplitude of the narrowband signal s; 5e-6 m in the paper [m].
    frequency : float
        Frequency of s; 60 Hz in the paper [Hz].
    phase : float
        Phase of s at t = 0 [rad].
    broadband_rms : float
        RMS of the optional white broadband noise n; 0 (off) as in the paper [m].
    seed : int
        Seed of the broadband noise generator [-].
    """

    amplitude: float = 5.0e-6
    frequency: float = 60.0
    phase: float = 0.0
    broadband_rms: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("amplitude", "frequency", "broadband_rms"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ConfigError(f"SensorNoise.{name} = {value!r} must be finite and >= 0")

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """s(t) + n(t) [m] at times ``t`` [s]."""
        t = np.asarray(t, dtype=float)
        out = self.amplitude * np.sin(2.0 * np.pi * self.frequency * t + self.phase)
        if self.broadband_rms > 0.0:
            out = out + self.broadband_rms * np.random.default_rng(self.seed).standard_normal(
                t.size)
        return out


@dataclass(frozen=True)
class LoopSettings:
    """How the milling loop is sampled and actuated.

    Attributes
    ----------
    control_rate : float
        Sample rate of the discrete controller, inverse and forward model; the
        real-time rate a controller would need (plant resonance ~1.3 kHz) [Hz].
    bias_field : float
        Bias field H_0 of the permanent magnet (Section 2.3); M_0 is reached on
        the initial curve from the demagnetized state [A/m].
    inverse : str
        Inverse filter of case ii: ``"algorithm1"`` (Algorithm 1) or ``"exact"`` [-].
    inverse_field_step : float
        Delta-H of Algorithm 1; "sufficiently large to permit real-time
        implementation" (Section 4) [A/m].
    scale_factor : float or None
        kappa of case iii, H = u / kappa; None: the chord slope of the biased
        loop the reference cycles (see module docstring) [1].
    tolerance : float
        Milling tolerance on |r - y| (Section 4: 1-2 um) [m].
    divergence_limit : float
        |r - y| above which the run is declared unstable and stopped [m].
    """

    control_rate: float = CONTROL_RATE
    bias_field: float = 0.0
    inverse: str = "algorithm1"
    inverse_field_step: float = 50.0
    scale_factor: float | None = None
    tolerance: float = 2.0e-6
    divergence_limit: float = 1.0e-3

    def __post_init__(self) -> None:
        if not (math.isfinite(self.control_rate) and self.control_rate > 0.0):
            raise ConfigError(
                f"LoopSettings.control_rate = {self.control_rate!r} must be a positive rate [Hz]"
            )
        if not math.isfinite(self.bias_field):
            raise ConfigError("LoopSettings.bias_field must be finite [A/m]")
        if self.inverse not in INVERSES:
            raise ConfigError(
                f"LoopSettings.inverse = {self.inverse!r}; use one of {', '.join(INVERSES)}"
            )
        for name in ("inverse_field_step", "tolerance", "divergence_limit"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"LoopSettings.{name} = {value!r} must be positive and finite")
        if self.scale_factor is not None and not (
            math.isfinite(self.scale_factor) and self.scale_factor > 0.0
        ):
            raise ConfigError(
                f"LoopSettings.scale_factor = {self.scale_factor!r} must be positive, or null "
                "for the chord slope"
            )


def _require_siso(system: StateSpace, what: str, input_name: str, output_name: str) -> None:
    """SimulationError unless ``system`` has one input and one output."""
    if system.ninputs != 1:
        raise SimulationError(f"{what} has {system.ninputs} inputs; expected 1 ({input_name})")
    if system.noutputs != 1:
        raise SimulationError(f"{what} has {system.noutputs} outputs; expected 1 ({output_name})")


def schur_controller(controller: StateSpace, dt: float
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ZOH-sampled controller in real Schur coordinates: (Z^T A_d Z, Z^T B_d, C Z).

    An orthogonal similarity (well conditioned, same input-output map) that makes
    A_d upper quasi-triangular, halving the per-sample matrix-vector product.
    """
    ad, bd = zoh(controller, dt)
    if ad.shape[0] == 0:
        return ad, bd, controller.C
    s, z = scipy.linalg.schur(ad, output="real")
    s = np.triu(s, -1)
    return np.ascontiguousarray(s), np.ascontiguousarray(z.T @ bd), np.ascontiguousarray(
        controller.C @ z)


# -- relay model arrays for the compiled kernels ---------------------------------------
def relay_arrays(model: HomogenizedEnergyModel) -> tuple:
    """The model tuple the loop hands to the shared relay kernels (14).

    ``(thresholds, perm, weights, slope, offset, jump_scale)``: the model's own
    sorted thresholds, permutations and weights (see
    :mod:`hystctl.models.relay_kernels`) and the affine map M = slope H +
    offset + jump_scale sum(w Delta).
    """
    return (*model.relays.kernel_args, float(model.slope),
            float(model.offset), float(model.jump_scale))


def bias_state(model: HomogenizedEnergyModel, bias_field: float) -> RelayState:
    """Relay state at H_0, reached on the initial curve from H = 0 (field = H_0)."""
    state = model.initial_state(0.0)
    model.step_reference(state, bias_field)
    state.cache[0] = float(model.relays.weights @ state.orientation)
    state.cache[1] = 0.0
    return state


def _magnetization(arrays: tuple, state: RelayState) -> float:
    """M [A/m] of (14) for a bias state, from its cached sum(w Delta)."""
    return arrays[3] * state.field + arrays[4] + arrays[5] * float(state.cache[0])


def chord_scale_factor(model: HomogenizedEnergyModel, bias_field: float, v_min: float,
                       v_max: float) -> float:
    """kappa [1]: chord slope of the biased loop between M_0 + v_min and M_0 + v_max."""
    state = bias_state(model, bias_field)
    m0 = _magnetization(relay_arrays(model), state)
    fields = []
    h = state.field
    for target in (m0 + v_max, m0 + v_min, m0 + v_max, m0 + v_min):
        h, _, _ = kern.exact_inverse_step(
            *model.relays.kernel_args, state.orientation, state.cache, h,
            model.slope, model.offset, model.jump_scale, target, False)
        fields.append(h)
    h_hi, h_lo = fields[2], fields[3]
    if not h_hi > h_lo:
        raise SimulationError("case iii: degenerate biased loop; cannot form the chord slope")
    return (v_max - v_min) / (h_hi - h_lo)



def check_sampled_stability(plant: StateSpace, controller: StateSpace, dt: float) -> None:
    """SimulationError if the step cannot resolve the plant or destabilizes the sampled loop.

    The rate must exceed twice the plant's natural frequency (Nyquist), and the
    sampled linear loop (case i) must be stable whenever the continuous one is.
    """
    f_n = float(np.max(np.abs(np.linalg.eigvals(plant.A)))) / (2.0 * np.pi)
    if 1.0 / dt < 2.0 * f_n:
        raise SimulationError(
            f"control step {dt:.3g} s is too large: {1.0 / dt:g} Hz is below twice the plant's "
            f"{f_n:.0f} Hz natural frequency (Nyquist); raise loop.control_rate to at least "
            f"{2.0 * f_n:.0f} Hz"
        )
    if not _continuous_stable(plant, controller):
        return  # the run itself will diverge and be flagged unstable
    rho = _sampled_radius(plant, controller, dt)
    if rho >= 1.0:
        rate = 1.0 / dt
        needed = next((r for r in rate * 2.0 ** np.arange(1, 8)
                       if _sampled_radius(plant, controller, 1.0 / r) < 1.0), None)
        fix = (f"raise loop.control_rate to at least {needed:.0f} Hz" if needed else
               f"no rate up to {rate * 128:.0f} Hz works: the controller has almost no "
               "delay margin; re-synthesize it")
        raise SimulationError(
            f"control step {dt:.3g} s is too large for a stable sampled loop (spectral radius "
            f"{rho:.4f} >= 1 at {rate:g} Hz although the continuous loop is stable); {fix}"
        )


def _continuous_stable(plant: StateSpace, controller: StateSpace) -> bool:
    acl = feedback_loop(plant, controller).A
    return float(np.max(np.linalg.eigvals(acl).real)) < 0.0


def _sampled_radius(plant: StateSpace, controller: StateSpace, dt: float) -> float:
    """Spectral radius of the sampled linear loop (case i) at step ``dt``."""
    loop = sampled_feedback_loop(plant, controller, dt)[0]
    return float(np.max(np.abs(np.linalg.eigvals(loop))))


def _sampled_controller(ctrl: StateSpace, reference_part: Any, reference: Any,
                        t: np.ndarray, dt: float) -> tuple:
    """The kernel's controller arrays: (A_c, B_c, C_c) in Schur form and, for a 2-DOF
    controller, its reference column B_r, feed-through D_r and r one sample ahead
    (empty otherwise), all on the one shared state."""
    if reference_part is None:
        ac, bc, cc = schur_controller(ctrl, dt)
        return ac, bc, cc, np.zeros(0), 0.0, np.zeros(0)
    ref = as_statespace(reference_part, "reference part", SimulationError)
    if ref.ninputs != 1 or not np.array_equal(ref.A, ctrl.A) \
            or not np.array_equal(ref.C, ctrl.C):
        raise SimulationError("the reference part of a 2-DOF controller must be one-input "
                              "and share A and C with its feedback part")
    joint = ss(ctrl.A, np.hstack([ctrl.B, ref.B]), ctrl.C, np.hstack([ctrl.D, ref.D]))
    ac, bc2, cc = schur_controller(joint, dt)
    return (ac, np.ascontiguousarray(bc2[:, :1]), cc, np.ascontiguousarray(bc2[:, 1]),
            float(ref.D[0, 0]), np.ascontiguousarray(reference(t + dt), dtype=float))


def simulate(
    case: str,
    controller: Any,
    plant: StateSpace,
    model: HomogenizedEnergyModel,
    reference: ReferenceTrajectory | None = None,
    noise: SensorNoise | None = None,
    settings: LoopSettings | None = None,
    *,
    inverse_model: HomogenizedEnergyModel | None = None,
    initial_state: np.ndarray | None = None,
    feedforward: Any = None,
    reference_part: StateSpace | None = None,
    repetitive: Any = None,
) -> ClosedLoopResult:
    """Simulate the milling loop of Section 4 for one disturbance case.

    Parameters
    ----------
    case : str
        ``case-i``, ``case-ii`` or ``case-iii``.
    controller : StateSpace-like
        Continuous-time controller K, input e [m], output u [A/m].
    plant : StateSpace
        Transducer model (21), input v = M - M_0 [A/m], output y [m].
    model : HomogenizedEnergyModel or DynamicLossHEM
        The rod's hysteresis model (14) (the "real" material), quasi-static or with
        Bertotti's dynamic field (rate dependence).
    reference, noise, settings
        Reference trajectory, sensor noise and loop settings; defaults as in Section 4.
    inverse_model : HomogenizedEnergyModel or DynamicLossHEM, optional
        Model the inverse filter and the scale factor are built from; defaults
        to ``model`` (no mismatch).  With a dynamic field the inverse adds the
        field its own model needs for the rate it asks for; kappa is the
        quasi-static chord of its static part.
    initial_state : ndarray, optional
        Plant state (y [m], y' [m/s]) at t = 0; default at rest (zero).  The
        ensembles of :func:`ensemble_members` perturb it at round-off level.
    feedforward : callable, optional
        ``feedforward(t, dt)`` -> u_ff [A/m] at the sample times ``t`` [s] of step
        ``dt`` [s], added to the controller's command (the structure ``feedforward``,
        :mod:`hystctl.control.feedforward`); default none.
    reference_part : StateSpace, optional
        A 2-DOF controller's part on the reference (same A and C as ``controller``, one
        input): the loop runs the two-input K, x' = A x + B e + B_r r, u = C x + D e +
        D_r r, on one state, ZOH-sampled, with r read one control sample ahead (the ZOH
        staircase of r and the hold of u are a sample of lag at the stroke frequency).
        One shared state, so an open-loop unstable K is stabilized by the loop as
        designed.
    repetitive : RepetitiveController, optional
        A plug-in repetitive part (:mod:`hystctl.control.repetitive`) designed for this
        control rate: its correction, learned period by period from the milling phase
        on, is added to the error the controller reads.

    Returns
    -------
    ClosedLoopResult
        With ``metrics.unstable`` set (and the series truncated) if the error
        grew past ``settings.divergence_limit``.
    """
    check_case(case)
    reference = reference or ReferenceTrajectory()
    noise = noise or SensorNoise()
    settings = settings or LoopSettings()
    ctrl, plant = _checked_loop(controller, plant)
    inverse_model = inverse_model or model
    rod, plant_tau, plant_g = loop_model(model, "rod")
    nominal, inv_tau, inv_g = loop_model(inverse_model, "inverse")
    dt = 1.0 / settings.control_rate
    check_sampled_stability(plant, ctrl, dt)

    t = _sample_times(reference, settings.control_rate)
    n = t.size
    r = reference(t)
    meas_noise = noise(t)
    ap, bp = zoh(plant, dt)
    ac, bc, cc, bref, dref, rnext = _sampled_controller(ctrl, reference_part, reference, t,
                                                        dt)

    plant_arrays = relay_arrays(rod)
    inv_arrays = relay_arrays(nominal)
    plant_state = bias_state(rod, settings.bias_field)
    inv_state = bias_state(nominal, settings.bias_field)
    bias_m = _magnetization(plant_arrays, plant_state)
    bias_m_nominal = _magnetization(inv_arrays, inv_state)
    kappa = loop_scale_factor(plant, nominal, reference, settings, r)
    dynamics = np.array([dt, plant_tau, plant_g, inv_tau, inv_g])
    uff = (np.zeros(n) if feedforward is None
           else np.ascontiguousarray(feedforward(t, dt), dtype=float))

    if repetitive is not None:  # the same design at this rate (the halved-step check)
        repetitive = _repetitive_at_rate(repetitive, settings.control_rate, plant, ctrl,
                                         reference_part)
    rc = _repetitive_arrays(repetitive, settings.control_rate, reference, t)
    out = [np.full(n, np.nan) for _ in range(5)]
    start = time.perf_counter()
    done, unstable, evals = kernels.closed_loop(
        _CASE_CODE[case], r, meas_noise, ac, bc, cc, ctrl.D, ap, bp, plant.C,
        plant_arrays, plant_state.orientation, plant_state.cache,
        inv_arrays, inv_state.orientation, inv_state.cache,
        float(settings.bias_field), bias_m, bias_m_nominal,
        float(settings.inverse_field_step), 0 if settings.inverse == "algorithm1" else 1,
        float(kappa), float(settings.divergence_limit), dynamics, uff, bref, dref, rnext,
        _initial_state(initial_state), *out, *rc,
    )
    wall = time.perf_counter() - start
    # The inverse aims at the nominal M_0 + u; the plant input is M - M_0 about the
    # plant's own bias, which (21) is linearized about.
    y, u, h, m, d = out
    keep = done + 1 if unstable else done
    keep = min(keep, n)
    sl = slice(0, keep)
    e = r[sl] - y[sl]
    judged = (None if repetitive is None
              else judged_start(reference, repetitive.judge_after_periods))
    metrics = milling_metrics(t[sl], e, d[sl], reference, settings.tolerance, bool(unstable),
                              float(t[keep - 1]), judged)
    learning = (None if repetitive is None or unstable else learning_metrics(
        t[sl], e, reference, settings.tolerance * 1e6, repetitive.judge_after_periods))
    return ClosedLoopResult(
        case=case, t=t[sl], r=r[sl], y=y[sl], y_measured=y[sl] + meas_noise[sl], e=e,
        u=u[sl], H=h[sl], M=m[sl], d=d[sl], metrics=metrics,
        bias_field=float(settings.bias_field), bias_magnetization=bias_m,
        scale_factor=float(kappa), control_rate=float(settings.control_rate),
        forward_evaluations=int(evals), wall_time=wall,
        diagnostics=(None if unstable else error_diagnostics(t[sl], r[sl], e, reference,
                                                               noise.frequency)),
        learning=learning,
    )


def _checked_loop(controller: Any, plant: Any) -> tuple[StateSpace, StateSpace]:
    """The controller and the plant as single-input single-output state spaces, the
    plant with the two states of (21)."""
    ctrl = as_statespace(controller, "controller", SimulationError)
    _require_siso(ctrl, "controller", "tracking error e [m]", "u [A/m]")
    plant = as_statespace(plant, "plant", SimulationError)
    _require_siso(plant, "plant", "v [A/m]", "y [m]")
    if plant.A.shape != (2, 2):
        raise SimulationError(f"plant has {plant.A.shape[0]} states; (21) has 2")
    return ctrl, plant


def _repetitive_at_rate(repetitive: Any, control_rate: float, plant: StateSpace,
                        ctrl: StateSpace, reference_part: Any) -> Any:
    """The repetitive part's design at ``control_rate`` (:func:`at_rate`)."""
    return at_rate(repetitive, control_rate, plant, ctrl,
                   None if reference_part is None
                   else as_statespace(reference_part, "reference part", SimulationError))


def _repetitive_arrays(rc: Any, control_rate: float, reference: ReferenceTrajectory,
                       t: np.ndarray) -> tuple:
    """The kernel's repetitive arguments (q, Q L, N, lag of Q L, first milling sample,
    notch, to the reference input); none: empty filters."""
    if rc is None:
        return np.zeros(0), np.zeros(0), 1, 0, 0, np.zeros(0), False
    if abs(rc.rate - control_rate) > 1e-9 * control_rate:
        raise SimulationError(f"the repetitive part was designed for {rc.rate:g} Hz, the loop "
                              f"runs at {control_rate:g} Hz; synthesize it for the loop's "
                              "rate (repetitive.control_rate = loop.control_rate)")
    if abs(rc.stroke_frequency - reference.stroke_frequency) > 1e-9 * rc.stroke_frequency:
        raise SimulationError(f"the repetitive part repeats {rc.stroke_frequency:g} Hz, the "
                              f"stroke is {reference.stroke_frequency:g} Hz; set "
                              "repetitive.stroke_frequency to the stroke's")
    start = int(np.searchsorted(t, reference.milling_start - 1e-12))
    return (np.ascontiguousarray(rc.q, dtype=float), np.ascontiguousarray(rc.ql, dtype=float),
            int(rc.period), int(rc.ql_start), start,
            np.ascontiguousarray(rc.notch, dtype=float), bool(rc.reference))


def loop_model(model: Any, role: str) -> tuple[HomogenizedEnergyModel, float, float]:
    """(static HEM, tau [s], g) of a model the compiled loop can run as ``role``.

    The loop runs the relay model (14), alone or inside Bertotti's dynamic field
    (:class:`~hystctl.models.extensions.DynamicLossHEM`); anything else (a thermal
    kernel, a sensor artefact) is refused in one line.
    """
    if isinstance(model, HomogenizedEnergyModel):
        return model, 0.0, 0.0
    if isinstance(model, DynamicLossHEM):
        return model.inner, model.time_constant, model.excess_coefficient
    raise SimulationError(
        f"the closed loop runs the homogenized energy model, quasi-static or with rate "
        f"dependence; the {role} model is a {type(model).__name__}"
    )


def _initial_state(x: np.ndarray | None) -> np.ndarray:
    """The plant's initial state as the kernel takes it: a finite float 2-vector."""
    if x is None:
        return np.zeros(2)
    x = np.ascontiguousarray(x, dtype=float).reshape(-1)
    if x.shape != (2,) or not np.all(np.isfinite(x)):
        raise SimulationError(f"initial_state must be a finite (y, y') pair, got {x!r}")
    return x


def _sample_times(reference: ReferenceTrajectory, control_rate: float) -> np.ndarray:
    """The loop's sample times [s]: one per control sample from 0 to ``end_time``."""
    n = int(math.floor(reference.end_time * control_rate)) + 1
    return np.arange(n) * (1.0 / control_rate)


def loop_scale_factor(plant: StateSpace, inverse_model: HomogenizedEnergyModel,
                      reference: ReferenceTrajectory, settings: LoopSettings,
                      r: np.ndarray | None = None) -> float:
    """kappa [1] the loop runs with: ``settings.scale_factor``, or else the chord slope of
    the biased loop between the magnetizations the sampled reference's extremes need.

    It depends only on the inverse's model, the bias field and the reference (sampled
    at ``settings.control_rate``; ``r`` passes those samples if already at hand), not
    on the case or the controller.
    """
    if settings.scale_factor is not None:
        return float(settings.scale_factor)
    if r is None:
        r = reference(_sample_times(reference, settings.control_rate))
    gain = float((-plant.C @ np.linalg.solve(plant.A, plant.B))[0, 0])  # static y / v
    r_lo, r_hi = float(r.min()), float(r.max())
    return chord_scale_factor(inverse_model, settings.bias_field, r_lo / gain, r_hi / gain)


def inverse_cost(model: HomogenizedEnergyModel, bias_field: float, targets: np.ndarray,
                 inverse: str, field_step: float, repeats: int) -> dict[str, float]:
    """Cost of the compiled inverse on a magnetization signal, per sample.

    Parameters
    ----------
    model : HomogenizedEnergyModel
        The inverse's model (14).
    bias_field : float
        H_0 the inverse starts from [A/m].
    targets : ndarray
        Target magnetization per control sample, M_0 + u [A/m].
    inverse : str
        ``"algorithm1"`` or ``"exact"``.
    field_step : float
        Delta-H of Algorithm 1 [A/m].
    repeats : int
        Timing repeats; the median is kept (wall-clock on a shared machine is
        indicative only; the evaluation count is the deterministic cost) [-].

    Returns
    -------
    dict
        ``evaluations_per_sample`` [-] (deterministic), ``us_per_sample`` [us]
        (median of ``repeats``), ``us_per_sample_spread`` [us] (max - min over the
        repeats), ``timing_repeats`` [-], and ``max_abs_error`` [A/m] of M(H) -
        target with the inverse's own model.
    """
    targets = np.ascontiguousarray(targets, dtype=float)
    times = []
    evals = 0
    fields = np.empty_like(targets)
    mags = np.empty_like(targets)
    brackets = np.empty_like(targets)
    for _ in range(max(1, repeats)):
        st = bias_state(model, bias_field)
        args = (*model.relays.kernel_args, st.orientation, st.cache,
                float(bias_field), model.slope, model.offset, model.jump_scale, targets)
        start = time.perf_counter()
        if inverse == "algorithm1":
            evals = kern.algorithm1_trajectory(*args, float(field_step), kernels.NO_STEP_LIMIT,
                                               fields, mags, brackets)
        else:  # switched side inside a jump, as in the loop
            evals = kern.exact_inverse_trajectory(*args, False, fields, mags)
        times.append(time.perf_counter() - start)
    st = bias_state(model, bias_field)
    realized = np.empty_like(targets)
    kern.trajectory(*model.relays.kernel_args, st.orientation, st.cache,
                    float(bias_field), fields, model.slope, model.offset, model.jump_scale,
                    realized)
    per = np.array(times) / targets.size * 1e6
    return {
        "us_per_sample": float(np.median(per)),
        "us_per_sample_spread": float(per.max() - per.min()),
        "timing_repeats": len(times),
        "evaluations_per_sample": evals / targets.size,
        "max_abs_error": float(np.max(np.abs(realized - targets))),
    }
