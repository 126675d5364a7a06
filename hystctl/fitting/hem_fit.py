"""The result of the HEM fit behind ``hystctl fit`` (:class:`HEMFit`).

Split out of :mod:`hystctl.fitting.procedure`, which re-exports it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hystctl.fitting.intervals import Profile
from hystctl.fitting.least_squares import FitResult
from hystctl.models.base import HysteresisModel
from hystctl.models.parameters import HEMParameters


@dataclass(frozen=True)
class HEMFit:
    """What :func:`fit_hem` found (values [SI] unless stated).

    Attributes
    ----------
    best, first : FitResult
        The final least-squares fit and the first one (the same object when no
        profile refit beat it).
    model : HysteresisModel
        The fitted model (14).
    parameters : HEMParameters
        Its parameters.
    symbols, confidence : dict
        Paper symbol -> value, and -> 95 % half-width or None (see ``reasons``).
    estimates : dict
        Every reported quantity (fitted observables, C/eta, C*M_R) -> value.
    half_widths : dict
        Quantity -> 95 % half-width, or None.
    intervals : dict
        Quantity -> (lower, upper) with None for an open side, or None.
    one_sided : dict
        Quantity -> {"lower": ..., "upper": ...} of a one-sided profile interval.
    reasons : dict
        Symbol or quantity -> why it has no interval [-].
    held, fixed : dict
        Parameters held at the configured reference (fit.hold_if_weak), and every
        fixed value (those and zeta without strain data).
    profiles : dict
        Profiled parameter -> :class:`~hystctl.fitting.intervals.Profile`.
    kappa : float
        Residual autocorrelation inflation of the variances [1].
    nfev : int
        Model evaluations over all refits [-].
    weak_directions : list of dict
        Jacobian directions below max(weak_threshold, rcond) (see FitRunResult) [-].
    use_strain : bool
        Whether strain data were fitted [-].
    notes : list of str
        Every step and finding, in order [-].
    """

    best: FitResult
    first: FitResult
    model: HysteresisModel
    parameters: HEMParameters
    symbols: dict[str, float]
    confidence: dict[str, float | None]
    estimates: dict[str, float]
    half_widths: dict[str, float | None]
    intervals: dict[str, tuple[float, float | None] | None]
    one_sided: dict[str, dict[str, float | None]]
    reasons: dict[str, str]
    held: dict[str, float]
    fixed: dict[str, float]
    profiles: dict[str, Profile]
    kappa: float
    nfev: int
    weak_directions: list[dict]
    use_strain: bool
    notes: list[str] = field(default_factory=list)
