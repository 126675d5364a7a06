"""The settings of the HEM fit behind ``hystctl fit`` (:class:`FitSettings`).

Split out of :mod:`hystctl.fitting.procedure`, which re-exports it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hystctl.errors import ConfigError
from hystctl.fitting.hem import HEM_OBSERVABLE_NAMES
from hystctl.fitting.projection import HEM_SHAPE_NAMES


@dataclass(frozen=True)
class FitSettings:
    """How the least-squares fit runs.

    Attributes
    ----------
    use_strain : bool
        Fit strain-H data where present (and zeta with it) [-].
    strain_weight : float
        Weight of the range-scaled strain residuals against the M ones [1].
    max_nfev : int
        Most residual evaluations per least-squares run [-].
    bounds_factor : float
        Each parameter is bounded to [initial / f, initial * f] [1].
    weak_threshold : float
        Relative singular value of the final fit's scaled Jacobian below which
        a direction is reported as poorly determined (below rcond = 1e-3 it is
        not identifiable, so the effective threshold is max(this, rcond)), in the
        notes and ``weak_directions`` [1].
    hold_if_weak : tuple of str
        Parameters held at their reference value (paper symbols); empty by
        default: holding a parameter at the truth is not a recovery [-].
    profile : tuple of str
        Weakly determined parameters given a profile-likelihood interval
        instead of a Jacobian one (default Hc_bar) [-].
    profile_points : int
        Sweep points of the profiled parameter over its data-driven range
        (:func:`hystctl.fitting.hem_shape_grid`; 4 refinements around the
        estimate follow), 3..16 [-].
    search_points : int
        Grid points per density width in the variable-projection search (the
        interaction width gets 2 more), 4..24 [-].
    resolution_check : float
        Second-quadrature refit at this fraction of the points (0: off) [1].
    """

    use_strain: bool = True
    strain_weight: float = 1.0
    max_nfev: int = 200
    bounds_factor: float = 1000.0
    weak_threshold: float = 1e-2
    hold_if_weak: tuple[str, ...] = ()
    profile: tuple[str, ...] = ("Hc_bar",)
    profile_points: int = 7
    search_points: int = 10
    resolution_check: float = 0.75

    def __post_init__(self) -> None:
        if self.max_nfev < 1:
            raise ConfigError(f"FitSettings.max_nfev = {self.max_nfev} must be >= 1")
        if not (self.strain_weight > 0 and math.isfinite(self.strain_weight)):
            raise ConfigError(f"FitSettings.strain_weight = {self.strain_weight!r} must be > 0")
        if not self.bounds_factor > 1:
            raise ConfigError(f"FitSettings.bounds_factor = {self.bounds_factor!r} must be > 1")
        if not (0 < self.weak_threshold < 1):
            raise ConfigError(
                f"FitSettings.weak_threshold = {self.weak_threshold!r} must be in (0, 1)"
            )
        for name in self.profile:
            if name not in HEM_SHAPE_NAMES:
                raise ConfigError(
                    f"FitSettings.profile: {name!r} cannot be profiled; profile a shape "
                    f"parameter ({', '.join(HEM_SHAPE_NAMES)})"
                )
        for key in ("hold_if_weak", "profile"):
            for name in getattr(self, key):
                if name not in HEM_OBSERVABLE_NAMES:
                    raise ConfigError(
                        f"FitSettings.{key}: unknown parameter {name!r}; use "
                        f"{', '.join(HEM_OBSERVABLE_NAMES)}"
                    )
        if not 3 <= self.profile_points <= 16:
            raise ConfigError(
                f"FitSettings.profile_points = {self.profile_points} must be in 3..16"
            )
        if not 4 <= self.search_points <= 24:
            raise ConfigError(
                f"FitSettings.search_points = {self.search_points} must be in 4..24"
            )
        if not 0 <= self.resolution_check < 1:
            raise ConfigError(
                f"FitSettings.resolution_check = {self.resolution_check!r} must be in [0, 1)"
            )
