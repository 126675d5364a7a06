"""The built-in causes, one module each: what a cause owns (its parameters and bounds,
its refit policy, its model-free evidence, its plausibility checks, its step in the
model) is in its module, as a :class:`~hystctl.diagnosis.causes.base.Cause` record
``CAUSE``.  :mod:`hystctl.diagnosis.catalogue` registers them (table order below);
a plugin registers its own record the same way (:func:`~hystctl.diagnosis.catalogue.register`).
"""

from __future__ import annotations

from hystctl.diagnosis.causes import (
    density_shape,
    lognormal_coercivity,
    quartic_magnetostriction,
    rate_dependence,
    sensor_delay,
    sensor_offset,
    thermal_relaxation,
)

#: The built-in causes in table order; the general density last.
BUILT_IN_CAUSES = tuple(m.CAUSE for m in (
    rate_dependence, thermal_relaxation, lognormal_coercivity, quartic_magnetostriction,
    sensor_delay, sensor_offset, density_shape))
