"""Figure 7 of the paper: inverse compensation errors d of Algorithm 1 and the exact inverse.

Section 2.2, "Example - Inverse Compensation": a 1 Hz sinusoidal target
magnetization of magnitude 4e5 A/m goes through the inverse; the fields it
returns go through the forward model (14); d is the resulting magnetization
minus the target, plotted absolute and relative to 4e5 A/m.  The paper uses
Algorithm 1 with Delta-H = 2 and reports relative errors under 1 %.

This module runs one such experiment and returns an :class:`InvertResult`;
it does no file I/O.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from hystctl.errors import ConfigError
from hystctl.inverse import Algorithm1Inverse, ExactInverse
from hystctl.models.hem import HomogenizedEnergyModel
from hystctl.models.parameters import HEMParameters, QuadratureSettings, parameter_set


def _positive(obj: object, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not (math.isfinite(value) and value > 0):
            raise ConfigError(
                f"{type(obj).__name__}.{name} = {value!r} must be a positive finite number"
            )


@dataclass(frozen=True)
class TargetSignal:
    """The target magnetization M(t) = amplitude sin(2 pi frequency t), t = k / sample_rate.

    Attributes
    ----------
    amplitude : float
        Magnitude of the target magnetization sine [A/m].
    frequency : float
        Frequency of the sine [Hz].
    sample_rate : float
        Sampling rate of the inverse filter [Hz]; must exceed twice the frequency.
    duration : float
        Length of the signal [s].
    """

    amplitude: float = 4.0e5
    frequency: float = 1.0
    sample_rate: float = 1000.0
    duration: float = 2.0

    def __post_init__(self) -> None:
        _positive(self, "amplitude", "frequency", "sample_rate", "duration")
        if self.sample_rate <= 2.0 * self.frequency:
            raise ConfigError(
                f"TargetSignal.sample_rate = {self.sample_rate:g} Hz must exceed twice the "
                f"frequency ({2 * self.frequency:g} Hz); raise sample_rate"
            )
        if self.samples < 2:
            raise ConfigError(
                "TargetSignal: duration * sample_rate gives fewer than 2 samples; "
                "lengthen duration"
            )

    @property
    def samples(self) -> int:
        """Number of samples [-]."""
        return int(math.floor(self.duration * self.sample_rate + 1e-9)) + 1

    def time(self) -> np.ndarray:
        """Sample times [s]."""
        return np.arange(self.samples) / self.sample_rate

    def magnetization(self) -> np.ndarray:
        """Target magnetization [A/m]."""
        return self.amplitude * np.sin(2.0 * np.pi * self.frequency * self.time())


@dataclass(frozen=True)
class InverseSettings:
    """Settings of the two inverses.

    Attributes
    ----------
    field_step : float
        Delta-H of Algorithm 1 [A/m]; 2 in Figure 7.
    nearest_side : bool
        Exact inverse: inside a relay jump, take the side nearer the target [-].
    initial_field : float
        Field at which both inverses and the forward check start [A/m].
    """

    field_step: float = 2.0
    nearest_side: bool = True
    initial_field: float = 0.0

    def __post_init__(self) -> None:
        _positive(self, "field_step")
        if not math.isfinite(self.initial_field):
            raise ConfigError("InverseSettings.initial_field must be finite [A/m]")


@dataclass(frozen=True)
class InvertConfig:
    """Configuration of ``hystctl invert`` (Figure 7).

    Attributes
    ----------
    material : str
        Named parameter set of :mod:`hystctl.models.parameters` [-].
    quadrature : QuadratureSettings
        Discretization of the densities of (14).
    signal : TargetSignal
        The target magnetization.
    inverse : InverseSettings
        Settings of the inverses.

    Examples
    --------
    >>> from hystctl import InvertConfig
    >>> config = InvertConfig()
    >>> config.material, config.signal.amplitude, config.inverse.field_step  # [A/m]
    ('terfenol-d', 400000.0, 2.0)
    """

    material: str = "terfenol-d"
    quadrature: QuadratureSettings = field(default_factory=QuadratureSettings)
    signal: TargetSignal = field(default_factory=TargetSignal)
    inverse: InverseSettings = field(default_factory=InverseSettings)

    def __post_init__(self) -> None:
        parameter_set(self.material)  # unknown names raise ConfigError listing the known ones


@dataclass(frozen=True)
class InverseErrors:
    """Field and error d of one inverse along the signal.

    Attributes
    ----------
    field : ndarray
        Field returned by the inverse [A/m].
    magnetization : ndarray
        Forward model (14) driven by ``field`` [A/m].
    error : ndarray
        d = magnetization - target [A/m].
    seconds : float
        Wall time of the inversion of the whole signal, best of
        :data:`TIMING_REPEATS` warm runs [s].
    """

    field: np.ndarray
    magnetization: np.ndarray
    error: np.ndarray
    seconds: float

    def summary(self, amplitude: float) -> dict[str, float]:
        """Max and RMS of d [A/m] and the max relative error d / amplitude [1]."""
        max_abs = float(np.max(np.abs(self.error)))
        return {
            "max_abs_error_A_per_m": max_abs,
            "max_rel_error": max_abs / amplitude,
            "rms_abs_error_A_per_m": float(np.sqrt(np.mean(self.error**2))),
            "rms_rel_error": float(np.sqrt(np.mean(self.error**2))) / amplitude,
            "seconds": self.seconds,
        }


@dataclass(frozen=True)
class InvertResult:
    """Result of the Figure 7 experiment.

    Attributes
    ----------
    time : ndarray
        Sample times [s].
    target : ndarray
        Target magnetization [A/m].
    algorithm1, exact : InverseErrors
        Algorithm 1 and the exact inverse.
    amplitude : float
        Magnitude of the target, the scale of the relative error [A/m].
    field_step : float
        Delta-H of Algorithm 1 [A/m].
    jump_bound : float
        Largest jump of M at a relay switch of the discretized model [A/m].
    exact_error_bound : float
        Bound on the exact inverse's error (the jump bound, halved with nearest_side) [A/m].
    evaluations_algorithm1 : int
        Forward-model evaluations (14) made by Algorithm 1 [-].
    """

    time: np.ndarray
    target: np.ndarray
    algorithm1: InverseErrors
    exact: InverseErrors
    amplitude: float
    field_step: float
    jump_bound: float
    exact_error_bound: float
    evaluations_algorithm1: int

    @property
    def speedup(self) -> float:
        """Wall time of Algorithm 1 over that of the exact inverse [1]."""
        return self.algorithm1.seconds / self.exact.seconds

    def summary(self) -> dict:
        """Flat JSON-able summary (the ``--json`` output)."""
        return {
            "algorithm1": self.algorithm1.summary(self.amplitude),
            "exact": self.exact.summary(self.amplitude),
            "jump_bound_A_per_m": self.jump_bound,
            "jump_bound_rel": self.jump_bound / self.amplitude,
            "exact_error_bound_A_per_m": self.exact_error_bound,
            "field_step_A_per_m": self.field_step,
            "speedup_exact_vs_algorithm1": self.speedup,
            "timing": f"each inverse warmed up, then best of {TIMING_REPEATS} runs",
            "evaluations_algorithm1": self.evaluations_algorithm1,
            "samples": int(self.target.size),
            "paper_max_rel_error": PAPER_RELATIVE_ERROR,
            "verdict": self.verdict,
        }

    @property
    def verdict(self) -> str:
        """``pass`` where Algorithm 1's largest relative error d / amplitude is under the
        paper's 1 % (Figure 7), else ``fail``."""
        return "pass" if self.algorithm1.summary(self.amplitude)["max_rel_error"] < \
            PAPER_RELATIVE_ERROR else "fail"


#: Figure 7: "relative errors under 1%" of Algorithm 1 with Delta-H = 2 [1].
PAPER_RELATIVE_ERROR = 0.01


TIMING_REPEATS = 5
"""Timed runs of each inverse on the whole signal; the best counts [-].

Both inverses are warmed up first (a short run that compiles their numba
kernels), then timed alike: best of ``TIMING_REPEATS``."""


def _run(inverse, target: np.ndarray, field0: float) -> tuple[np.ndarray, float]:
    best = math.inf
    out = np.empty(0)
    for _ in range(TIMING_REPEATS):
        t0 = time.perf_counter()
        out = inverse.invert(target, field0)
        best = min(best, time.perf_counter() - t0)
    return out, best


def run_invert(config: InvertConfig, material: HEMParameters | None = None) -> InvertResult:
    """Run the Figure 7 experiment: target -> inverse -> forward model (14) -> d.

    What ``hystctl invert`` computes: both inverses (Algorithm 1 and the exact one)
    of the target magnetization, each timed (best of :data:`TIMING_REPEATS` warm runs),
    and the forward model driven by their fields.

    Parameters
    ----------
    config : InvertConfig
        The material, quadrature, target signal and inverse settings.
    material : HEMParameters, optional
        Replaces the named set ``config.material`` (e.g. a fitted model) [SI].

    Returns
    -------
    InvertResult
        Fields, magnetizations and errors d of both inverses; ``verdict`` against
        Figure 7's 1 %.

    Examples
    --------
    >>> from hystctl import InvertConfig, QuadratureSettings, run_invert
    >>> result = run_invert(InvertConfig(quadrature=QuadratureSettings(64, 64)))
    >>> result.verdict  # Algorithm 1 within Figure 7's 1 % of the target
    'pass'
    >>> bool(abs(result.exact.error).max() <= result.exact_error_bound)
    True
    """
    params = parameter_set(config.material) if material is None else material
    model = HomogenizedEnergyModel(params, config.quadrature)
    target = config.signal.magnetization()
    h0 = config.inverse.initial_field
    exact = ExactInverse(model, nearest_side=config.inverse.nearest_side)
    algorithm1 = Algorithm1Inverse(model, config.inverse.field_step)
    results = {}
    for name, inverse in (("exact", exact), ("algorithm1", algorithm1)):
        inverse.invert(target[:4], h0)  # compile (numba) and warm up outside the timing
        field_, seconds = _run(inverse, target, h0)
        m = model.magnetization(field_, state=model.initial_state(h0))  # forward (14)
        results[name] = InverseErrors(field_, m, m - target, seconds)
    return InvertResult(
        time=config.signal.time(),
        target=target,
        algorithm1=results["algorithm1"],
        exact=results["exact"],
        amplitude=config.signal.amplitude,
        field_step=config.inverse.field_step,
        jump_bound=exact.jump_bound,
        exact_error_bound=exact.error_bound,
        evaluations_algorithm1=algorithm1.last_evaluations,
    )
