"""Compiled per-sample kernels of the closed loop: relay model (14), inverses, the loop.

The closed-loop engine in :mod:`hystctl.simulation.closed_loop` runs every
sample of the milling simulation inside one numba function, so that the
controller, the inverse filter, the forward model and the exact plant update
cost about a microsecond per sample.  The relay kernels here mirror
:meth:`hystctl.models.hem.HomogenizedEnergyModel.step_reference` exactly and are
checked against it in ``tests/test_closed_loop.py``.

Relay bookkeeping (8): at any time the relays with up threshold
alpha = H_c - H_e <= H are up and those with down threshold beta = -H_c - H_e >= H
are down, so moving the field from H_old to H_new can only switch the relays
whose threshold lies between the two fields.  With the thresholds sorted, a
step costs a binary search plus the relays actually crossed.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: |u| beyond this [A/m] (100x the saturation scale of Terfenol-D) means the loop diverged;
#: it also bounds the work of one Algorithm 1 call.
U_LIMIT = 1.0e8

# Model tuple layout (see closed_loop.relay_arrays):
# (up_sorted, up_index, down_sorted, down_index, weights, slope, offset, jump_scale)


@njit(cache=True)
def _first_greater(a: np.ndarray, x: float) -> int:
    """Index of the first element of sorted ``a`` strictly greater than ``x``."""
    lo, hi = 0, a.size
    while lo < hi:
        mid = (lo + hi) // 2
        if a[mid] <= x:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True)
def _first_not_less(a: np.ndarray, x: float) -> int:
    """Index of the first element of sorted ``a`` that is >= ``x``."""
    lo, hi = 0, a.size
    while lo < hi:
        mid = (lo + hi) // 2
        if a[mid] < x:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True)
def crossed_range(model, h_old, h_new):
    """Sorted-threshold index range [i0, i1) the field crosses moving h_old -> h_new.

    Up thresholds in (h_old, h_new] when rising, down thresholds in [h_new, h_old)
    when falling.
    """
    if h_new > h_old:
        return _first_greater(model[0], h_old), _first_greater(model[0], h_new)
    if h_new < h_old:
        return _first_not_less(model[2], h_new), _first_not_less(model[2], h_old)
    return 0, 0


@njit(cache=True)
def scan_range(model, orient, rising, i0, i1, commit):
    """Change of sum(w * Delta) from the relays [i0, i1) of the crossed thresholds."""
    w = model[4]
    delta = 0.0
    if rising:
        up_i = model[1]
        for p in range(i0, i1):
            j = up_i[p]
            if orient[j] < 0.0:
                delta += 2.0 * w[j]
                if commit:
                    orient[j] = 1.0
    else:
        dn_i = model[3]
        for p in range(i0, i1):
            j = dn_i[p]
            if orient[j] > 0.0:
                delta -= 2.0 * w[j]
                if commit:
                    orient[j] = -1.0
    return delta


@njit(cache=True)
def relay_delta(model, orient, h_old, h_new, commit):
    """Change of sum(w * Delta) when the field moves h_old -> h_new; switch if ``commit``."""
    i0, i1 = crossed_range(model, h_old, h_new)
    return scan_range(model, orient, h_new > h_old, i0, i1, commit)


@njit(cache=True)
def magnetization(model, field, irreversible):
    """M [A/m] of (14): slope * H + offset + jump_scale * sum(w * Delta)."""
    return model[5] * field + model[6] + model[7] * irreversible


@njit(cache=True)
def new_state(model, field, irreversible):
    """Kernel state [field, sum(w Delta), p_up, p_dn] with the threshold pointers at ``field``.

    p_up indexes the first up threshold > field, p_dn the first down threshold >= field,
    so a step only walks the thresholds it crosses (no search).
    """
    st = np.empty(4)
    st[0] = field
    st[1] = irreversible
    st[2] = _first_greater(model[0], field)
    st[3] = _first_not_less(model[2], field)
    return st


@njit(cache=True)
def _walk(model, p_up, p_dn, h_new):
    """Pointers valid at ``h_new`` from pointers valid at the previous field."""
    up_s, dn_s = model[0], model[2]
    n = up_s.size
    while p_up < n and up_s[p_up] <= h_new:
        p_up += 1
    while p_up > 0 and up_s[p_up - 1] > h_new:
        p_up -= 1
    while p_dn < n and dn_s[p_dn] < h_new:
        p_dn += 1
    while p_dn > 0 and dn_s[p_dn - 1] >= h_new:
        p_dn -= 1
    return p_up, p_dn


@njit(cache=True)
def _move(model, orient, st, h_new, commit):
    """sum(w Delta) after moving the field of state ``st`` to ``h_new``; commit if asked."""
    p_up, p_dn = int(st[2]), int(st[3])
    q_up, q_dn = _walk(model, p_up, p_dn, h_new)
    h_old = st[0]
    if h_new > h_old:
        delta = scan_range(model, orient, True, p_up, q_up, commit)
    elif h_new < h_old:
        delta = scan_range(model, orient, False, q_dn, p_dn, commit)
    else:
        delta = 0.0
    s_new = st[1] + delta
    if commit:
        st[0] = h_new
        st[1] = s_new
        st[2] = q_up
        st[3] = q_dn
    return s_new


@njit(cache=True)
def step(model, orient, st, h_new):
    """Forward step of (14) to ``h_new`` for kernel state ``st``; returns M [A/m]."""
    s_new = _move(model, orient, st, h_new, True)
    return magnetization(model, h_new, s_new)


@njit(cache=True)
def forward_run(model, orient, irreversible, field0, fields):
    """Step the relay model (14) along ``fields`` from ``field0``; return M per sample."""
    out = np.empty(fields.size)
    st = new_state(model, field0, irreversible)
    for k in range(fields.size):
        out[k] = step(model, orient, st, fields[k])
    return out


@njit(cache=True)
def algorithm1_step(model, orient, st, target, field_step):
    """Algorithm 1 of Section 2.2: field that drives the internal model to ``target`` M.

    ``st`` is the kernel state of :func:`new_state`, updated in place.  The field
    is advanced in steps of ``field_step`` in the direction of dM = target - M
    until the predicted M passes the target, and the final field is interpolated
    linearly between the last two predictions.  The internal relay state is
    committed to the interpolated field, not to the overshoot.  Returns
    (field, number of forward evaluations).
    """
    h_a = st[0]
    m_a = magnetization(model, h_a, st[1])
    dm = target - m_a
    if dm == 0.0:
        return h_a, 0
    sgn = 1.0 if dm > 0.0 else -1.0
    evals = 0
    while True:
        h_b = h_a + sgn * field_step
        s_b = _move(model, orient, st, h_b, False)
        m_b = magnetization(model, h_b, s_b)
        evals += 1
        if sgn * (target - m_b) >= 0.0:
            _move(model, orient, st, h_b, True)
            h_a = h_b
            m_a = m_b
            continue
        h_new = h_a + (target - m_a) * (h_b - h_a) / (m_b - m_a)
        _move(model, orient, st, h_new, True)
        return h_new, evals


@njit(cache=True)
def exact_step(model, orient, st, target):
    """Exact inverse of (14): walk the switching thresholds to the field giving ``target``.

    Between thresholds M is affine in H with slope ``model[5]``; at a threshold
    it jumps.  A target inside a jump returns the threshold field (error bounded
    by the jump).  Returns (field, number of thresholds crossed).
    """
    up_s, dn_s = model[0], model[2]
    slope = model[5]
    crossed = 0
    m = magnetization(model, st[0], st[1])
    if target > m:
        while True:
            p = int(st[2])
            if p >= up_s.size or target <= magnetization(model, up_s[p], st[1]):
                _move(model, orient, st, st[0] + (target - m) / slope, True)
                break
            m = step(model, orient, st, up_s[p])
            crossed += 1
            if m >= target:
                break
    elif target < m:
        while True:
            p = int(st[3]) - 1
            if p < 0 or target >= magnetization(model, dn_s[p], st[1]):
                _move(model, orient, st, st[0] + (target - m) / slope, True)
                break
            m = step(model, orient, st, dn_s[p])
            crossed += 1
            if m <= target:
                break
    return st[0], crossed


@njit(cache=True)
def closed_loop(case, r, noise, ac, bc, cc, dc, ap, bp, cp,
                plant, plant_orient, plant_irr,
                inv, inv_orient, inv_irr,
                bias_field, bias_m, inv_bias_m, field_step, inverse_mode, scale, limit,
                out_y, out_u, out_h, out_m, out_d):
    """Run the sampled milling loop; return (samples done, unstable, forward evaluations).

    Per sample k (Section 4, Figure 10): y_k = C_p x_k; e_k = r_k - (y_k + noise_k);
    u_k = C_c xc_k + D_c e_k, xc_{k+1} = A_c xc_k + B_c e_k; the actuator maps u_k
    to the plant input v_k (case 0: v = u; case 1: inverse filter then forward
    model; case 2: H = u / scale then forward model; v = M - M_0); the plant
    (21) is advanced exactly over the sample with v held: x_{k+1} = A_p x_k + B_p v_k.
    """
    n = r.size
    nc = ac.shape[0]
    act = np.ascontiguousarray(ac.T)
    xc = np.zeros(nc)
    xc_new = np.zeros(nc)
    x0 = 0.0
    x1 = 0.0
    plant_state = new_state(plant, bias_field, plant_irr)
    inv_state = new_state(inv, bias_field, inv_irr)
    evals = 0
    for k in range(n):
        y = cp[0, 0] * x0 + cp[0, 1] * x1
        out_y[k] = y
        err = r[k] - (y + noise[k])
        if not (abs(r[k] - y) <= limit):
            return k, True, evals
        u = dc[0, 0] * err
        for i in range(nc):
            u += cc[0, i] * xc[i]
        # ac is upper quasi-triangular (real Schur form): skip the zero lower part; the
        # column-wise update has independent accumulators (vectorizes).
        for i in range(nc):
            xc_new[i] = bc[i, 0] * err
        for j in range(nc):
            xj = xc[j]
            for i in range(min(j + 2, nc)):
                xc_new[i] += act[j, i] * xj
        for i in range(nc):
            xc[i] = xc_new[i]
        if not abs(u) <= U_LIMIT:  # a diverging (or NaN) command: stop, flagged unstable
            return k, True, evals
        if case == 0:
            v = u
            h_coil = np.nan
            m_total = bias_m + u
        else:
            if case == 1:
                if inverse_mode == 0:
                    h_tot, ne = algorithm1_step(inv, inv_orient, inv_state, inv_bias_m + u,
                                                field_step)
                else:
                    h_tot, ne = exact_step(inv, inv_orient, inv_state, inv_bias_m + u)
                evals += ne
            else:
                h_tot = bias_field + u / scale
            m_total = step(plant, plant_orient, plant_state, h_tot)
            h_coil = h_tot - bias_field
            v = m_total - bias_m
        out_u[k] = u
        out_h[k] = h_coil
        out_m[k] = m_total
        out_d[k] = v - u
        n0 = ap[0, 0] * x0 + ap[0, 1] * x1 + bp[0, 0] * v
        n1 = ap[1, 0] * x0 + ap[1, 1] * x1 + bp[1, 0] * v
        x0 = n0
        x1 = n1
    return n, False, evals


@njit(cache=True)
def inverse_run(model, orient, field0, irreversible, targets, field_step, mode, out):
    """Run an inverse over a target signal (mode 0: Algorithm 1, 1: exact); fields in ``out``.

    Returns the number of forward evaluations (Algorithm 1) or thresholds crossed (exact).
    """
    total = 0
    state = new_state(model, field0, irreversible)
    for k in range(targets.size):
        if mode == 0:
            h, ne = algorithm1_step(model, orient, state, targets[k], field_step)
        else:
            h, ne = exact_step(model, orient, state, targets[k])
        out[k] = h
        total += ne
    return total
