"""Thermally activated kernel (5)-(6) of the homogenized energy model.

Each relay (i, j) of the discretized population (14) becomes a two-state
population: a fraction x_+ of its moments in the positive well, x_- = 1 - x_+
in the negative one, evolving by

    dx_+/dt = -p_{+-} x_+ + p_{-+} x_-                                  # (6)

Energy barriers.  With the piecewise-quadratic Helmholtz energy (1) and the
Gibbs energy G = psi - H M (2) (mu0 absorbed, so G is in (A/m)^2), the
positive well at effective field h = H + H_e has its minimum at
M_+ = M_R + h / eta, which exists for h > -H_c, with H_c = eta (M_R - M_I).
Its barrier to the inflection point M_I is

    G(h, M_I) - G(h, M_+) = (H_c + h)^2 / (2 eta),   h > -H_c,

and symmetrically (H_c - h)^2 / (2 eta) for the negative well, h < H_c.  Past
the coercive field the well is gone.

Large-barrier (Laplace) approximation of (6).  For barriers large compared with
kT/V, the integrals of exp(-G V / kT) over each well are dominated by the
quadratic neighbourhood of its minimum:
int_{M_I}^inf exp(-G V/kT) dM ~ exp(-G(h, M_+) V/kT) sqrt(2 pi kT / (V eta)).  Then

    p_{+-} = (1 / tau) exp(-(H_c + h)^2 V / (2 eta kT)),
    1 / tau = sqrt(kT / (2 pi m)) / sqrt(2 pi kT / (V eta)) = sqrt(V eta / m) / (2 pi),

an Arrhenius (Neel) rate whose attempt time tau does not depend on kT, and
<M_+-> = +-M_R + h / eta (the truncation of the Gaussian at M_I is neglected).
So the local magnetization is (7) with Delta replaced by 2 x_+ - 1, and the
bulk magnetization is (14) with the same slope, offset and jump scale as the
relay model.  A relay whose effective field is past its coercive field has no
metastable well: its population switches at once (the limit of the rate as the
barrier vanishes, beyond the reach of the approximation).  As kT/V -> 0 the
rates inside the wells vanish and the model reduces to the relay kernel (8).

Time stepping.  Over each step the field is held at its new value (zero-order
hold) and the linear two-state ODE is integrated exactly:
x_+(t + dt) = x_eq + (x_+(t) - x_eq) exp(-(p_{+-} + p_{-+}) dt), with
x_eq = p_{-+} / (p_{+-} + p_{-+}) = 1 / (1 + exp(-2 H_c h V / (eta kT))).
With dt = 0 (``time=None``) nothing relaxes: the model is the relay model.
The magnetoelastic term of (7) is not included (epsilon = 0, as in the paper).

Which relays a step visits.  ``step`` (:func:`_relax`) advances every relay.  A
trajectory (:meth:`_Populations.magnetization`, :func:`_banded_trajectory`) sorts the
relays by (H_c, H_e) once and, per group of equal H_c, keeps four edges that move with
the field: the relays below the first are at x = 0, those past the second at x = 1, and
those in the frozen core between the last two (|h| under H_c less the frozen distance)
cannot move.  A step visits only the relays that crossed an edge and the two creeping
bands; a held sample (the same field and dt as the last) repeats each banded relay's
cached step.  The populations are :func:`_relax`'s bit for bit (the same per-relay
arithmetic, :func:`_move`).  A creeping relay already at its x_eq (one back from past
its coercive field, on the same side) is left as it is without the exponentials.

The sum M = ... + sum_r w_r (2 x_r - 1).  Over relays in the model's order, in blocks
of :data:`SUM_BLOCK` relays; the block sums in groups of :data:`SUM_GROUP` blocks; the
group sums in order; each sum from 0.0, left to right (:func:`_weighted_sum`, which
``step`` uses).  A block whose relays did not move in a step has the same terms in the
same order, so its sum is the last step's to the last digit: a trajectory sums again
only the blocks a moved relay marks, and their groups, and is ``step``'s bit for bit.
The blocked order differs from one sum over every relay in order (the kernel until
2026-12-25) by round-off alone; its measured speed is in docs/diagnosis.md ("Known
gaps").  ``make bench`` reports the banded kernel's ratio to the plain kernel on a fixed
drive (``thermal_banded_speedup_vs_plain_*``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from functools import cached_property

import numpy as np
from numba import njit

from hystctl.errors import ConfigError
from hystctl.models.base import HysteresisModel, time_steps
from hystctl.models.hem import HomogenizedEnergyModel
from hystctl.models.nonparametric import RelayWeights, initial_orientation
from hystctl.models.parameters import HEMParameters, QuadratureSettings


@dataclass(frozen=True)
class ThermalParameters:
    """Thermal activation of the kernel (5)-(6).

    Attributes
    ----------
    thermal_energy_density : float
        Relative thermal energy kT/V, in the units of the Gibbs energy (2) with
        mu0 absorbed [A^2/m^2].  Barriers are (H_c +- h)^2 / (2 eta) in the same units.
    attempt_time : float
        tau = 2 pi sqrt(m / (V eta)), the inverse attempt rate of the
        large-barrier switching likelihoods p_{+-}, p_{-+} [s].
    """

    thermal_energy_density: float = 200.0
    attempt_time: float = 1.0e-9

    def __post_init__(self) -> None:
        for name in ("thermal_energy_density", "attempt_time"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(
                    f"ThermalParameters.{name} = {value!r} must be a positive finite number"
                )


@dataclass
class ThermalState:
    """History of the two-state relay populations.

    Attributes
    ----------
    x_plus : ndarray, shape (N_i * N_j,)
        Fraction x_+ of moments in the positive well of each relay, row-major [1].
    field : float
        Last applied field [A/m].
    """

    x_plus: np.ndarray
    field: float

    def copy(self) -> ThermalState:
        return ThermalState(self.x_plus.copy(), float(self.field))


FROZEN_EXPONENT = -40.0
"""Below this ln((p_{+-} + p_{-+}) dt) a relay is frozen over the step: its population
moves by less than exp(-40) = 4e-18 of its distance to equilibrium, under the
round-off of a fraction in [0, 1], so the exponentials are skipped [1]."""

SUM_BLOCK = 8
"""Relays per block of the sum M = ... + sum_r w_r (2 x_r - 1) (module doc) [-]."""

SUM_GROUP = 8
"""Blocks per group of that sum [-]."""

RELAXED_EXPONENT = math.log(-FROZEN_EXPONENT)
"""Above this ln(p_{+-} dt) (or ln(p_{-+} dt)) a relay reaches equilibrium over the step:
(p_{+-} + p_{-+}) dt > 40, so it is left less than exp(-40) = 4e-18 of its distance from
x_eq, and x = x_eq is set without the exponentials [1]."""


@njit(cache=True, nogil=True, inline="always")
def _step_constants(dt, tau, eta, kt):
    """(ln(dt / tau), the frozen distance [A/m]) of a step: a relay whose nearer barrier
    (c - |h|)^2 / (2 eta) exceeds kT (ln(dt/tau) - FROZEN) is frozen, so relays are
    compared by the distance c - |h| with no exponentials; -1 when nothing can move."""
    log_dt_tau = math.log(dt / tau) if dt > 0.0 else -math.inf
    reach = log_dt_tau - FROZEN_EXPONENT
    frozen = math.sqrt(2.0 * eta * kt * reach) if reach > 0.0 else -1.0
    return log_dt_tau, frozen


@njit(cache=True, nogil=True, inline="always")
def _move(h, c, x, log_dt_tau, frozen, eta, kt):
    """How a relay inside both wells (-c < h < c), at population ``x``, moves over the
    step: (0, -, -) not at all (frozen, or already at x_eq: x_eq + (x - x_eq) decay is
    then x itself, so the exponentials are skipped), (1, x_eq, -) relaxed to x_eq,
    (2, x_eq, decay) for x_eq + (x - x_eq) decay.

    :func:`_relax` and :func:`_creep` both call it, so their populations agree bit for
    bit (the divisions are kept as they were written before the banded kernel, so the
    populations are also those of every earlier version)."""
    a = c - abs(h)  # the lower barrier (c - |h|)^2 / (2 eta); the two differ by 2 c |h| / eta
    if not a < frozen:  # (so that a NaN field moves nothing)
        return 0, 0.0, 0.0
    # (p_{+-} + p_{-+}) dt in log form: no underflow for long holds
    exponent = log_dt_tau - a * a / (2.0 * eta * kt)
    if not exponent > FROZEN_EXPONENT:
        return 0, 0.0, 0.0
    # exp(-|b_+ - b_-| / kT), which also gives x_eq = 1 / (1 + exp(-2 c h / (eta kT))):
    # 1 / (1 + e) for h >= 0, e / (1 + e) for h < 0 (exactly 1 or 0 where e underflows)
    q = 2.0 * c * abs(h) / (eta * kt)
    if q < -FROZEN_EXPONENT:
        e = math.exp(-q)
        x_eq = 1.0 / (1.0 + e) if h >= 0.0 else e / (1.0 + e)
    else:
        e = 0.0
        x_eq = 1.0 if h >= 0.0 else 0.0
    if x == x_eq:  # e.g. a relay back from past its coercive field, on the same side
        return 0, x_eq, 0.0
    if exponent > RELAXED_EXPONENT:
        return 1, x_eq, 0.0  # relaxed: rate_dt > 40, exp(-rate_dt) is under 4e-18
    return 2, x_eq, math.exp(-(math.exp(exponent) * (1.0 + e)))


@njit(cache=True, nogil=True)
def _update(hc, he, x, field, dt, eta, kt, tau):
    """Advance every population to ``field`` [A/m] over ``dt`` [s]."""
    log_dt_tau, frozen = _step_constants(dt, tau, eta, kt)
    for r in range(x.size):
        h = field + he[r]
        c = hc[r]
        if h >= c:  # the negative well is gone
            x[r] = 1.0
        elif h <= -c:  # the positive well is gone
            x[r] = 0.0
        else:
            mode, x_eq, decay = _move(h, c, x[r], log_dt_tau, frozen, eta, kt)
            if mode == 1:
                x[r] = x_eq
            elif mode == 2:
                x[r] = x_eq + (x[r] - x_eq) * decay


@njit(cache=True, nogil=True)
def _weighted_sum(weights, x):
    """sum_r w_r (2 x_r - 1) over relays in the model's order, in the blocked order of
    the module doc (the order :func:`_banded_trajectory` keeps)."""
    n = x.size
    n_blocks = (n + SUM_BLOCK - 1) // SUM_BLOCK
    s = 0.0
    for g0 in range(0, n_blocks, SUM_GROUP):
        group = 0.0
        for b in range(g0, min(g0 + SUM_GROUP, n_blocks)):
            block = 0.0
            for r in range(b * SUM_BLOCK, min((b + 1) * SUM_BLOCK, n)):
                block += weights[r] * (2.0 * x[r] - 1.0)
            group += block
        s += group
    return s


@njit(cache=True, nogil=True)
def _relax(hc, he, weights, x, field, dt, eta, kt, tau):
    """Advance every population to ``field`` [A/m] over ``dt`` [s]; return sum w (2x - 1)
    (:func:`_weighted_sum`)."""
    _update(hc, he, x, field, dt, eta, kt, tau)
    return _weighted_sum(weights, x)


@njit(cache=True, nogil=True)
def _trajectory(hc, he, weights, x, fields, dts, eta, kt, tau, slope, offset, jump, out):
    for k in range(fields.size):
        s = _relax(hc, he, weights, x, fields[k], dts[k], eta, kt, tau)
        out[k] = slope * fields[k] + offset + jump * s


@njit(cache=True, nogil=True)
def _walk(he, a, b, p, field, bound, strict):
    """First j in [a, b) with field + he[j] >= bound (> bound if ``strict``), else b.

    ``he`` is sorted on [a, b), so the predicate is false then true; the walk starts at
    the last step's answer ``p`` and moves only as far as the field has."""
    p = min(max(p, a), b)

    def above(j):
        v = field + he[j]
        return v > bound if strict else v >= bound

    while p > a and above(p - 1):
        p -= 1
    while p < b and not above(p):
        p += 1
    return p


@njit(cache=True, nogil=True)
def _creep(he, x, mode, x_eq_of, decay_of, j0, j1, c, field, log_dt_tau, frozen, eta, kt,
           model_of, dirty):
    """:func:`_relax`'s arithmetic on relays j0..j1-1 of coercive field ``c`` (none past
    it), caching each one's step for a hold; marks the sum block of each relay moved."""
    for j in range(j0, j1):
        how, x_eq, decay = _move(field + he[j], c, x[j], log_dt_tau, frozen, eta, kt)
        mode[j] = how
        if how != 0:
            x_eq_of[j], decay_of[j] = x_eq, decay
            x[j] = x_eq if how == 1 else x_eq + (x[j] - x_eq) * decay
            dirty[model_of[j] // SUM_BLOCK] = True


@njit(cache=True, nogil=True)
def _held(x, mode, x_eq_of, decay_of, j0, j1, model_of, dirty):
    """Repeat each relay's last step on j0..j1-1 (the field and dt unchanged)."""
    for j in range(j0, j1):
        if mode[j] == 1:
            x[j] = x_eq_of[j]
        elif mode[j] == 2:
            x[j] = x_eq_of[j] + (x[j] - x_eq_of[j]) * decay_of[j]
        else:
            continue
        dirty[model_of[j] // SUM_BLOCK] = True


@njit(cache=True, nogil=True)
def _set(x, j0, j1, value, model_of, dirty):
    """x = ``value`` on relays j0..j1-1 (they crossed a coercive field), marked."""
    for j in range(j0, j1):
        x[j] = value
        dirty[model_of[j] // SUM_BLOCK] = True


@njit(cache=True, nogil=True)
def _banded_step(hc, he, starts, x, edges, mode, x_eq_of, decay_of, field, dt, held,
                 eta, kt, tau, model_of, dirty):
    """Advance one step as :func:`_relax` does, touching only the relays that can move.

    Per group g of equal H_c (sorted by H_e, from ``starts[g]``), ``edges[g]`` holds
    (first relay with h > -H_c, first with h >= H_c, the frozen core's two ends): below
    the first every relay is at x = 0, from the second at x = 1, and inside the core
    (|h| at most H_c - frozen, less a margin over round-off) no relay moves.  Only the
    relays that crossed a coercive field since the last step and the two bands between
    the edges and the core are visited.  Each relay it moves marks its block of the sum
    (``dirty``, by its index ``model_of`` in the model's order)."""
    log_dt_tau, frozen = _step_constants(dt, tau, eta, kt)
    for g in range(starts.size - 1):
        a, b = starts[g], starts[g + 1]
        c = hc[a]
        if held:
            _held(x, mode, x_eq_of, decay_of, edges[g, 0], edges[g, 2], model_of, dirty)
            _held(x, mode, x_eq_of, decay_of, edges[g, 3], edges[g, 1], model_of, dirty)
            continue
        lo_old, hi_old = edges[g, 0], edges[g, 1]
        hi = _walk(he, a, b, hi_old, field, c, False)
        lo = min(_walk(he, a, b, lo_old, field, -c, True), hi)
        _set(x, lo_old, lo, 0.0, model_of, dirty)  # crossed -H_c since the last step
        _set(x, hi, hi_old, 1.0, model_of, dirty)  # crossed +H_c
        c0, c1 = lo, hi  # nothing moves inside the wells (dt = 0 or too short)
        if frozen > 0.0:
            # the core's bound less a margin well over the round-off of c - |h| (a
            # relay between the core and the true frozen edge is visited and gets
            # _move's own test, so the margin costs only work, never a digit)
            core = (c - frozen) - 1e-12 * (c + frozen)
            if core >= 0.0:
                c0 = min(max(_walk(he, a, b, edges[g, 2], field, -core, False), lo), hi)
                c1 = min(max(_walk(he, a, b, edges[g, 3], field, core, True), c0), hi)
            else:
                c0 = c1 = hi
            _creep(he, x, mode, x_eq_of, decay_of, lo, c0, c, field, log_dt_tau, frozen,
                   eta, kt, model_of, dirty)
            _creep(he, x, mode, x_eq_of, decay_of, c1, hi, c, field, log_dt_tau, frozen,
                   eta, kt, model_of, dirty)
        edges[g, 0], edges[g, 1], edges[g, 2], edges[g, 3] = lo, hi, c0, c1


@njit(cache=True, nogil=True)
def _banded_trajectory(hc, he, weights, rank, starts, x, fields, dts, eta, kt, tau, slope,
                       offset, jump, out):
    """:func:`_trajectory` on relays sorted by (H_c, H_e) in groups ``starts`` (relay r of
    the model's own order at ``rank[r]``), bit for bit: the same populations x, and
    sum_r w_r (2 x_r - 1) summed as :func:`_weighted_sum` sums it, with ``weights`` in
    the model's order.  The sum of a block whose relays did not move is the last step's
    (the same terms in the same order), so only the marked blocks and their groups are
    summed again."""
    n_groups = starts.size - 1
    n = x.size
    edges = np.empty((n_groups, 4), dtype=np.int64)
    for g in range(n_groups):  # as if every relay had crossed at the first step
        edges[g, 0] = starts[g]
        edges[g, 1] = starts[g + 1]
        edges[g, 2] = edges[g, 3] = starts[g]
    mode = np.zeros(n, dtype=np.int8)
    x_eq_of = np.zeros(n)
    decay_of = np.zeros(n)
    model_of = np.empty(n, dtype=np.int64)
    for r in range(n):
        model_of[rank[r]] = r
    n_blocks = (n + SUM_BLOCK - 1) // SUM_BLOCK
    n_sums = (n_blocks + SUM_GROUP - 1) // SUM_GROUP
    dirty = np.ones(n_blocks, dtype=np.bool_)
    block = np.zeros(n_blocks)
    group = np.zeros(n_sums)
    for k in range(fields.size):
        held = k > 0 and fields[k] == fields[k - 1] and dts[k] == dts[k - 1]
        _banded_step(hc, he, starts, x, edges, mode, x_eq_of, decay_of, fields[k], dts[k],
                     held, eta, kt, tau, model_of, dirty)
        for q in range(n_sums):
            moved = False
            for b in range(q * SUM_GROUP, min((q + 1) * SUM_GROUP, n_blocks)):
                if dirty[b]:
                    acc = 0.0
                    for r in range(b * SUM_BLOCK, min((b + 1) * SUM_BLOCK, n)):
                        acc += weights[r] * (2.0 * x[rank[r]] - 1.0)
                    block[b] = acc
                    dirty[b] = False
                    moved = True
            if moved:
                acc = 0.0
                for b in range(q * SUM_GROUP, min((q + 1) * SUM_GROUP, n_blocks)):
                    acc += block[b]
                group[q] = acc
        s = 0.0
        for q in range(n_sums):
            s += group[q]
        out[k] = slope * fields[k] + offset + jump * s


class _Populations(HysteresisModel):
    """The stepping of the two-state populations (6) shared by :class:`ThermalHEM` and
    :class:`ThermalRelays`: M = slope H + offset + jump_scale sum_r w_r (2 x_r - 1).

    A subclass gives ``slope``, ``offset``, ``jump_scale``, :meth:`_relays` (H_c, H_e
    and w of every relay), :meth:`switching_constants` and :meth:`initial_state`.
    """

    slope: float
    offset: float
    jump_scale: float

    def _relays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raise NotImplementedError

    def switching_constants(self) -> tuple[float, float, float]:
        raise NotImplementedError

    def step(self, state: ThermalState, field: float, dt: float = 0.0) -> float:
        """Advance to ``field`` [A/m], relaxing over ``dt`` [s]; return M [A/m]."""
        if dt < 0:
            raise ValueError(f"dt = {dt} s must be >= 0 (time must not decrease)")
        s = _relax(*self._relays(), state.x_plus, float(field), float(dt),
                   *self.switching_constants())
        state.field = float(field)
        return self.slope * state.field + self.offset + self.jump_scale * s

    def magnetization(
        self,
        field: np.ndarray,
        time: np.ndarray | None = None,
        state: ThermalState | None = None,
    ) -> np.ndarray:
        """M [A/m] along ``field`` [A/m] at ``time`` [s], in one compiled loop."""
        field = np.ascontiguousarray(field, dtype=float)
        if field.size == 0:
            return np.empty(0)
        dts = np.ascontiguousarray(time_steps(field.size, time))
        if np.any(dts < 0):
            raise ValueError("time must be non-decreasing")
        st = self.initial_state(float(field[0])) if state is None else state.copy()
        out = np.empty_like(field)
        constants = (*self.switching_constants(), self.slope, self.offset, self.jump_scale)
        bands = self._bands
        if bands is None or not np.all(np.isfinite(field)):
            _trajectory(*self._relays(), st.x_plus, field, dts, *constants, out)
            return out
        order, rank, hc, he, starts = bands
        x = st.x_plus if order is None else st.x_plus[order]
        _banded_trajectory(hc, he, self._relays()[2], rank, starts, np.ascontiguousarray(x),
                           field, dts, *constants, out)
        return out

    @cached_property
    def _bands(self) -> tuple | None:
        """The relays sorted by (H_c, H_e), with the start of each group of equal H_c,
        for :func:`_banded_trajectory`: (order, or None where already sorted; the rank
        of each relay in that order; H_c and H_e sorted; the starts); None where a
        coercive field is negative or a field is not finite (the plain kernel then).
        Computed once per model (its relays do not change)."""
        hc, he, _ = self._relays()
        if hc.size == 0 or np.any(hc < 0) or not np.all(np.isfinite(hc + he)):
            return None
        order = np.lexsort((he, hc))
        rank = np.empty(order.size, dtype=np.int64)
        rank[order] = np.arange(order.size)
        if np.array_equal(order, np.arange(order.size)):  # sorted already
            order = None
        hcs, hes = (hc, he) if order is None else (np.ascontiguousarray(hc[order]),
                                                   np.ascontiguousarray(he[order]))
        new_group = np.flatnonzero(hcs[1:] != hcs[:-1]) + 1
        starts = np.concatenate(([0], new_group, [hc.size])).astype(np.int64)
        return order, rank, hcs, hes, starts


class ThermalHEM(_Populations):
    """Homogenized energy model (14) with the thermally activated kernel (5)-(6).

    Parameters
    ----------
    params : HEMParameters
        Material parameters [SI]; ``kernel_strain`` must be 0.
    quadrature : QuadratureSettings
        Discretization of the densities.
    thermal : ThermalParameters
        kT/V and the attempt time.

    Attributes
    ----------
    relay_coercive_fields, relay_interaction_fields : ndarray
        H_c and H_I of every relay, flattened in the order of ``relay_weights`` [A/m].
    relay_weights : ndarray
        The quadrature weights of (14), one per relay [1].
    """

    name = "thermal_relaxation"

    def __init__(
        self,
        params: HEMParameters,
        quadrature: QuadratureSettings | None = None,
        thermal: ThermalParameters | None = None,
    ) -> None:
        if params.kernel_strain != 0.0:
            raise ConfigError(
                "ThermalHEM: HEMParameters.kernel_strain must be 0 (the thermal kernel "
                "uses the barriers of (1)-(2) without the magnetoelastic term)"
            )
        self.params = params
        self.thermal = thermal or ThermalParameters()
        self.base = HomogenizedEnergyModel(params, quadrature)
        self.quadrature = self.base.quadrature
        self.grid = self.base.grid
        self.slope, self.offset, self.jump_scale = (
            self.base.slope, self.base.offset, self.base.jump_scale,
        )
        n_c, n_e = self.grid.weights.shape
        self.relay_coercive_fields = np.ascontiguousarray(
            np.repeat(self.grid.coercive_fields, n_e))
        self.relay_interaction_fields = np.ascontiguousarray(
            np.tile(self.grid.interaction_fields, n_c))
        self.relay_weights = self.base.relays.weights

    def _relays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.relay_coercive_fields, self.relay_interaction_fields, self.relay_weights

    def initial_state(self, field: float = 0.0) -> ThermalState:
        """Populations of the relay model's initial state xi (8): x_+ = (Delta + 1) / 2."""
        relays = self.base.initial_state(field)
        return ThermalState(0.5 * (relays.orientation + 1.0), float(field))

    def switching_constants(self) -> tuple[float, float, float]:
        """(eta [1], kT/V [A^2/m^2], tau [s]): the constants of the switching rates (6)."""
        p = self.params
        return p.reciprocal_slope, self.thermal.thermal_energy_density, self.thermal.attempt_time

    def strain(self, magnetization: np.ndarray) -> np.ndarray:
        """Magnetostriction lambda = zeta M^2 [1], as for the relay model."""
        return self.base.strain(magnetization)

    def parameters_dict(self) -> dict:
        return {**self.base.parameters_dict(), "thermal": asdict(self.thermal)}


class ThermalRelays(_Populations):
    """Free relay weights (:class:`~hystctl.models.nonparametric.RelayWeights`) with the
    thermally activated kernel (5)-(6): M = chi H + M_0 + sum_r W_r (2 x_r - 1).

    The populations of :class:`ThermalHEM` on the relays of a nonparametric density.
    The rates and x_eq of (6) depend on eta and kT/V only through their product (the
    barriers (H_c +- h)^2 / (2 eta) always appear over kT/V), so here eta = 1 and
    ``thermal.thermal_energy_density`` is eta kT/V [A^2/m^2].  As kT/V -> 0 the model is
    :class:`~hystctl.models.nonparametric.NonparametricRelayModel` of the same weights.

    Parameters
    ----------
    weights : RelayWeights
    thermal : ThermalParameters
    """

    name = "thermal_relaxation"

    def __init__(self, weights: RelayWeights, thermal: ThermalParameters) -> None:
        self.weights = weights
        self.thermal = thermal
        self._hc = np.ascontiguousarray(weights.coercive_fields, dtype=float)
        self._he = np.ascontiguousarray(weights.interaction_fields, dtype=float)
        self._w = np.ascontiguousarray(weights.weights, dtype=float)
        self.slope, self.offset, self.jump_scale = (float(weights.susceptibility),
                                                    float(weights.offset), 1.0)

    def _relays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self._hc, self._he, self._w

    def switching_constants(self) -> tuple[float, float, float]:
        """(eta = 1, eta kT/V [A^2/m^2], tau [s]) of the switching rates (6)."""
        return 1.0, self.thermal.thermal_energy_density, self.thermal.attempt_time

    def initial_state(self, field: float = 0.0) -> ThermalState:
        """Populations of the relay model's initial state (8): x_+ = (Delta + 1) / 2."""
        return ThermalState(0.5 * (initial_orientation(self.weights, field) + 1.0),
                            float(field))

    def strain(self, magnetization: np.ndarray) -> np.ndarray:
        """zeta M^2 [1] where the weights give a coupling."""
        zeta = self.weights.magnetoelastic_coupling
        if zeta is None:
            raise NotImplementedError("this relay population has no strain model")
        return zeta * np.asarray(magnetization, dtype=float) ** 2

    def parameters_dict(self) -> dict:
        return {"relays": int(self._w.size), "susceptibility": self.slope,
                "offset": self.offset, "thermal": asdict(self.thermal)}


@njit(cache=True, nogil=True)
def population_design(hc, he, cell, share, x, fields, dts, eta, kt, tau, out):
    """The columns of M that multiply each cell's weight, along a history [1].

    For fixed kT/V the populations x_r(t) of (6) depend on the field history alone, so
    M = chi H + M_0 + sum_r W_r (2 x_r - 1) is linear in the weights: ``out[k, j]``
    accumulates ``share[r] (2 x_r(t_k) - 1)`` over the relays r of cell ``cell[r] = j``
    (a cell's weight spread over its relays in the shares ``share``).  ``x`` holds the
    initial populations and is advanced.
    """
    for k in range(fields.size):
        _update(hc, he, x, fields[k], dts[k], eta, kt, tau)
        for r in range(x.size):
            out[k, cell[r]] += share[r] * (2.0 * x[r] - 1.0)
