"""Compiled kernels of the relay model (14): the one implementation of its physics.

Everything that moves relays lives here and is shared: the model's fast step
and trajectory (:mod:`hystctl.models.hem`), Algorithm 1 and the exact inverse
(:mod:`hystctl.inverse`), and the closed-loop engine
(:mod:`hystctl.simulation.kernels`, whose numba loop calls these functions).

The relays of the discretized population (14) switch up at H_c - H_e and down at
-H_c - H_e (8).  Both threshold sets are kept sorted, with permutation arrays
back to the row-major relay index, so a step from H_prev to H touches only the
relays whose thresholds lie in the crossed interval: (H_prev, H] when the field
rises, [H, H_prev) when it falls.  This relies on the invariant every state made
by ``initial_state`` and the steps keeps: relays with an up threshold <= field
are up, relays with a down threshold >= field are down.

The irreversible sum S = sum_ij w_ij Delta_ij is kept incrementally (a flip
changes it by +-2 w_ij).  To stop floating-point drift from accumulating over
long runs, S is recomputed exactly (one O(N) pass) whenever the number of flips
since the last exact sum exceeds N: the amortized cost stays O(1) per flip and
the rounding error stays at the level of a single N-term sum.

Arrays shared by all kernels
----------------------------
thresholds : (2, N) float64
    Row 0: up thresholds sorted ascending; row 1: down thresholds sorted ascending [A/m].
perm : (2, N) int64
    Relay index of each sorted threshold (row 0 for up, row 1 for down).
weights : (N,) float64
    Relay weights w_ij of (14), row-major [A^2/m^2].
orientation : (N,) float64
    Relay orientations Delta_ij = +-1, mutated in place [1].
cache : (2,) float64
    cache[0]: the irreversible sum S, NaN when unknown; cache[1]: flips since
    S was last computed exactly.  Mutated in place.
slope, offset, jump_scale : float
    The affine map of (14): M = slope * H + offset + jump_scale * S.

Modules: :mod:`.step` (the forward step and trajectory, the cell sums), :mod:`.algorithm1`
(Algorithm 1), :mod:`.exact` (the exact inverse) and :mod:`.dynamic` (the rate-dependent
step); every name of ``__all__`` is importable from here.
"""


from __future__ import annotations

from hystctl.models.relay_kernels.algorithm1 import (
    algorithm1_full_sum_trajectory,
    algorithm1_step,
    algorithm1_trajectory,
)
from hystctl.models.relay_kernels.dynamic import (
    dynamic_advance,
    dynamic_field,
    dynamic_residual,
    dynamic_segment_root,
)
from hystctl.models.relay_kernels.exact import exact_inverse_step, exact_inverse_trajectory
from hystctl.models.relay_kernels.step import advance, cell_states, irreversible_sum, trajectory

__all__ = [
    "advance",
    "algorithm1_full_sum_trajectory",
    "algorithm1_step",
    "algorithm1_trajectory",
    "cell_states",
    "dynamic_advance",
    "dynamic_field",
    "dynamic_residual",
    "dynamic_segment_root",
    "exact_inverse_step",
    "exact_inverse_trajectory",
    "irreversible_sum",
    "trajectory",
]
