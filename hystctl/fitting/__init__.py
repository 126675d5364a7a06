"""Fitting hysteresis models to measured M-H and strain-H data.

* :mod:`~hystctl.fitting.least_squares`: generic bounded least squares for any
  :class:`~hystctl.models.base.HysteresisModel` built by ``build(values)``
  (:func:`fit_model`, :class:`FitResult`, :func:`predict`); diagnosis reuses it
  for the extended models.
* :mod:`~hystctl.fitting.hem`: the homogenized energy model (14) in its
  identifiable coordinates.
* :mod:`~hystctl.fitting.projection`: variable projection (exact amplitudes for a
  density shape) and the global shape search.
* :mod:`~hystctl.fitting.intervals`: degrees of freedom, residual variance,
  t-quantile, autocorrelation inflation, the positive-interval rule and the
  profile likelihood: every interval the package reports goes through it.
* :mod:`~hystctl.fitting.procedure`: the HEM fit behind ``hystctl fit`` (global
  search, profiles, resolution check, intervals of every reported quantity).
"""

from hystctl.fitting.hem import (
    HEM_FIT_NAMES,
    HEM_OBSERVABLE_NAMES,
    HEM_SYMBOL_FIELDS,
    hem_combinations,
    hem_density_sum,
    hem_observable_parameters,
    hem_observable_parametrization,
    hem_observables,
    hem_parametrization,
    loop_coercivity,
)
from hystctl.fitting.intervals import autocorrelation_factor, positive_interval_reason
from hystctl.fitting.least_squares import (
    COVARIANCE_STEP,
    DEFAULT_RCOND,
    LOADING_THRESHOLD,
    RMSE,
    FitParameter,
    FitResult,
    Identifiability,
    NullDirection,
    default_diff_step,
    fit_model,
    identifiability,
    lattice_spacing,
    predict,
    rmse,
    settle,
)
from hystctl.fitting.projection import (
    HEM_AMPLITUDE_NAMES,
    HEM_SHAPE_NAMES,
    HEMVariableProjection,
    ProjectedFit,
    hem_shape_grid,
)

__all__ = [
    "COVARIANCE_STEP", "DEFAULT_RCOND", "FitParameter", "FitResult",
    "HEMVariableProjection", "HEM_AMPLITUDE_NAMES", "HEM_FIT_NAMES", "HEM_OBSERVABLE_NAMES",
    "HEM_SHAPE_NAMES", "HEM_SYMBOL_FIELDS", "Identifiability", "LOADING_THRESHOLD",
    "NullDirection", "ProjectedFit", "RMSE", "autocorrelation_factor", "default_diff_step",
    "settle",
    "fit_model", "hem_combinations", "hem_density_sum", "hem_observable_parameters",
    "hem_observable_parametrization", "hem_observables", "hem_parametrization",
    "hem_shape_grid", "identifiability", "lattice_spacing", "loop_coercivity",
    "positive_interval_reason", "predict", "rmse"
]
