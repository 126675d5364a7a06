"""``density_shape``: the general static density (nonparametric relay weights).

Relay weights on a coercive/interaction grid by NNLS, their smoothness by
cross-validation (:mod:`hystctl.diagnosis.density`); ``lognormal_coercivity`` is its
parametric special case.  It replaces every base parameter and is the static base of
further tests once accepted, so it is no extension: the model is the fitted relay model
itself.
"""

from __future__ import annotations

from hystctl.diagnosis.causes.base import Cause, in_minor_loops, needs_two_training
from hystctl.diagnosis.coordinates import BASE_NAMES
from hystctl.diagnosis.fingerprints import fingerprint_lognormal

NAME = "density_shape"

CAUSE = Cause(
    NAME, "two or more training files",
    "static residual structure against H on the slowest loops",
    "nonparametric relay weights on a coercive/interaction grid (NNLS, smoothness by "
    "cross-validation)",
    (),
    fingerprint_lognormal, needs_two_training, replaces=BASE_NAMES,
    kind="static", general_density=True, fit="density", shows_in=in_minor_loops,
)
