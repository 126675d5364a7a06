"""The fit of the homogenized energy model behind ``hystctl fit``: search, profiles, intervals.

:func:`fit_hem` runs the procedure; each step is stated in the result's notes.

1. Variable projection (:class:`~hystctl.fitting.projection.HEMVariableProjection`):
   for a density shape (Hc_bar, b, b_bar) the amplitudes (chi, M_irr, zeta) are
   solved exactly, so the search runs over the shape only.  The profiled parameter
   (Hc_bar) is swept over ``profile_points`` log-spaced values of its data-driven
   range (:func:`~hystctl.fitting.projection.hem_shape_grid`); at each, a 2-D grid
   over (b, b_bar) plus Nelder-Mead from the best grid minima.  The lowest sweep
   point is refined in 3-D, then all observables are polished by least squares
   (:func:`~hystctl.fitting.least_squares.fit_model`), eta held at the reference.
2. Profile likelihood: every sweep point, and four more at 0.5, 0.75, 4/3, 2 times
   the estimate (each a fresh 2-D global search), is polished with the profiled
   parameter fixed.  The 95 % interval is where the cost rises by 0.5 chi2_1(0.95)
   s^2 kappa (:mod:`hystctl.fitting.intervals`) plus the measured optimization
   noise (first fit vs re-polish, non-monotone profile drops, and the
   relay-staircase jitter of the cost at 0.3 % shape changes), interpolated in the
   signed root between profile points; no crossing below the estimate gives the
   one-sided lower end 0, none on either side: not identifiable (null).
3. Optimization/discretization uncertainty: refit (profiled parameters held at
   their estimate; projected Nelder-Mead, then least squares) at a second
   quadrature, ``resolution_check`` times the points; the shift of every quantity
   is added in quadrature to its Jacobian (delta-method, kappa-inflated)
   half-width.  The conditional dependence on a profiled parameter across its
   interval (slopes from the nearest profile points) is added linearly.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from hystctl.errors import FitError
from hystctl.fitting.fit_settings import FitSettings
from hystctl.fitting.hem import (
    HEM_OBSERVABLE_NAMES,
    HEM_SYMBOL_FIELDS,
    hem_observable_parameters,
    hem_observable_parametrization,
    hem_observables,
)
from hystctl.fitting.hem_fit import HEMFit
from hystctl.fitting.intervals import (
    Profile,
    autocorrelation_factor,
    chi2_quantile,
    degrees_of_freedom,
    delta_half_width,
    positive_interval_reason,
    profile_interval,
    profile_report,
    residual_variance,
)
from hystctl.fitting.least_squares import LOADING_THRESHOLD, FitParameter, FitResult, fit_model
from hystctl.fitting.projection import (
    HEM_AMPLITUDE_NAMES,
    HEM_SHAPE_NAMES,
    HEMVariableProjection,
    ProjectedFit,
    hem_shape_grid,
)
from hystctl.measurements import Experiment
from hystctl.models.parameters import HEMParameters, QuadratureSettings

#: Multiples of the estimate at which every profile is refitted after the sweep [1].
PROFILE_FACTORS = (0.5, 0.75, 4.0 / 3.0, 2.0)

#: Relative shape change of the staircase-jitter probe, and the number of probes [1], [-].
JITTER_STEP, JITTER_PROBES = 0.003, 8


#: A refitted profile point: (profiled value, cost, the other fitted values).
ProfilePoint = tuple[float, float, dict[str, float]]


class _Procedure:
    """The state one :func:`fit_hem` run shares between its steps."""

    def __init__(self, base: HEMParameters, quad: QuadratureSettings, fs: FitSettings,
                 experiments: list[Experiment]) -> None:
        self.base, self.quad, self.fs, self.experiments = base, quad, fs, experiments
        self.build = hem_observable_parametrization(base, quad)
        has_strain = any(e.strain is not None for e in experiments)
        self.use_strain = fs.use_strain and has_strain
        self._hold_fixed(base, quad, fs)
        self.names = [n for n in HEM_OBSERVABLE_NAMES if n not in self.fixed]
        self.amp_fixed = {k: v for k, v in self.fixed.items() if k in HEM_AMPLITUDE_NAMES}
        self.shape_fixed = {k: v for k, v in self.fixed.items() if k in HEM_SHAPE_NAMES}
        self.vp = HEMVariableProjection(base, quad, experiments, use_strain=self.use_strain,
                                        strain_weight=fs.strain_weight, fixed=self.amp_fixed)
        self.grid = hem_shape_grid(
            experiments, base, points=(fs.profile_points, fs.search_points,
                                       fs.search_points + 2))
        self.shape_free = [n for n in HEM_SHAPE_NAMES if n not in self.fixed]
        self.profiled = [n for n in fs.profile if n in self.shape_free]
        self.bounds: dict[str, tuple[float, float]] = {}
        self.nfev = 0

    def _hold_fixed(self, base: HEMParameters, quad: QuadratureSettings,
                    fs: FitSettings) -> None:
        """The values the fit holds (zeta without strain data, ``fit.hold_if_weak``) in
        :attr:`fixed` and :attr:`held`, each with its note in :attr:`notes`."""
        self.notes = [
            "fitted in the observables chi = C sum(w)/eta (reversible susceptibility) and "
            "M_irr = C M_R sum(w) (irreversible saturation) with the density shape; C, M_R "
            "and eta enter (14) only through these, so eta is held at the reference "
            f"{base.reciprocal_slope:g} and C/eta = chi/sum(w), C*M_R = M_irr/sum(w) are "
            "reported as the identifiable combinations",
        ]
        self.fixed: dict[str, float] = {}
        if not self.use_strain:
            self.fixed["zeta"] = base.magnetoelastic_coupling
            self.notes.append(
                f"no strain data fitted: zeta is held at the reference "
                f"{base.magnetoelastic_coupling:g} m^2/A^2 and has no interval"
            )
        self.held = {n: hem_observables(base, quad)[n] for n in fs.hold_if_weak}
        for n, v in self.held.items():
            self.notes.append(f"{n} held at the configured reference {v:.4g} (fit.hold_if_weak)")
        self.fixed.update(self.held)

    # -- step 1: global search and the first fit -------------------------------------------
    def global_search(self) -> tuple[ProjectedFit, dict[str, list]]:
        """The best projected shape (and the sweep of the first profiled parameter)."""
        vp, grid = self.vp, self.grid
        sweep: dict[str, list] = {}
        if self.profiled:
            # Profile sweep of the first profiled parameter over its whole data-driven
            # range (each point a global search over the other shape coordinates): it is
            # also the global search of the fit.
            pname = self.profiled[0]
            others = [n for n in self.shape_free if n != pname]
            sweep[pname] = []
            for v in grid[pname]:
                cands = vp.search({n: grid[n] for n in others},
                                  {**self.shape_fixed, pname: float(v)}, refine=2)
                sweep[pname].append((float(v), cands[0]))
            start = min((c for _, c in sweep[pname]), key=lambda c: c.cost)
        else:
            start = vp.search({n: grid[n] for n in self.shape_free}, self.shape_fixed,
                              refine=3)[0]
        start = vp.refine(start.values, self.shape_free, {n: 0.3 for n in self.shape_free})
        if not math.isfinite(start.cost):
            raise FitError("no density shape gives positive amplitudes (chi, M_irr, zeta) for "
                           "these data; check the sign convention and units of H and M")
        self.notes.append(
            f"variable projection: (chi, M_irr, zeta) solved exactly for each density shape; "
            f"global search over {', '.join(self.shape_free)} ({vp.nfev} projected "
            "evaluations: log-spaced data-driven grid, Nelder-Mead from the best grid minima) "
            f"gave cost {start.cost:.6g} before the least-squares polish of all parameters"
        )
        f = self.fs.bounds_factor
        self.bounds = {n: (start.values[n] / f, start.values[n] * f) for n in self.names}
        return start, sweep

    def fit_at(self, start: dict[str, float], free: list[str], extra: dict[str, float],
               quadrature: QuadratureSettings | None = None, aux: bool = False
               ) -> FitResult | None:
        """Least squares of ``free`` from ``start``, ``extra`` held besides the fixed values.

        Auxiliary refits (profile points, the resolution check) stop at ftol = xtol =
        1e-6: the relay staircase makes tighter tolerances meaningless there, and one
        that still does not converge is skipped (never reported).
        """
        quadrature = self.quad if quadrature is None else quadrature
        bounds = self.bounds
        pars = [FitParameter(n, float(np.clip(start[n], *bounds[n])), *bounds[n]) for n in free]
        b = (self.build if quadrature is self.quad
             else hem_observable_parametrization(self.base, quadrature))
        tol = dict(ftol=1e-6, xtol=1e-6) if aux else {}
        try:
            return fit_model(b, pars, self.experiments, fixed={**self.fixed, **extra},
                             use_strain=self.use_strain, strain_weight=self.fs.strain_weight,
                             max_nfev=self.fs.max_nfev, **tol)
        except FitError as exc:
            if not aux:
                raise
            self.notes.append(f"an auxiliary refit at {extra} was skipped: {exc}")
            return None

    # -- step 2: profiles ----------------------------------------------------------------
    def profile_point(self, pname: str, v: float, proj: ProjectedFit | None = None
                      ) -> ProfilePoint | None:
        """Global 2-D search (unless given) + least-squares polish at pname = v."""
        vp, grid = self.vp, self.grid
        others = [n for n in self.shape_free if n != pname]
        if proj is None:
            n0 = vp.nfev
            proj = vp.search({n: grid[n] for n in others}, {**self.shape_fixed, pname: v},
                             refine=2)[0]
            self.nfev += vp.nfev - n0
        free = [n for n in self.names if n != pname]
        r = (self.fit_at(proj.values, free, {pname: v}, aux=True) if math.isfinite(proj.cost)
             else None)
        if r is not None:
            self.nfev += r.nfev
        if r is not None and r.cost <= proj.cost:
            return (v, r.cost, r.values)
        return (v, proj.cost, {n: proj.values[n] for n in free}) if math.isfinite(
            proj.cost) else None

    def profile_all(self, best: FitResult, sweep: dict[str, list]
                    ) -> tuple[FitResult, dict[str, list[ProfilePoint]]]:
        """Every profiled parameter's refits; a lower profile point re-polishes the fit."""
        points: dict[str, list[ProfilePoint]] = {}
        for pname in self.profiled:
            if pname in sweep:
                pts = [self.profile_point(pname, v, c) for v, c in sweep[pname]]
            else:
                pts = [self.profile_point(pname, float(v)) for v in self.grid[pname]]
            pts = [p for p in pts if p is not None]
            low = min(pts, key=lambda t: t[1]) if pts else None
            if low is not None and low[1] < best.cost:
                polished = self.fit_at({**low[2], pname: low[0]}, self.names, {})
                self.nfev += polished.nfev
                self.notes.append(
                    f"profile of {pname}: the refit at {pname} = {low[0]:.4g} (cost "
                    f"{low[1]:.6g}) beat the first fit ({pname} = {best.values[pname]:.4g}, "
                    f"cost {best.cost:.6g}); re-polished from there to cost "
                    f"{polished.cost:.6g}"
                )
                if polished.cost < best.cost:
                    best = polished
            est = best.values[pname]
            for factor in PROFILE_FACTORS:
                v = float(np.clip(est * factor, *self.bounds[pname]))
                pt = self.profile_point(pname, v)
                if pt is not None:
                    pts.append(pt)
            points[pname] = pts
        return best, points

    def residual_statistics(self, best: FitResult) -> tuple[int, float, float]:
        """(degrees of freedom, residual variance s^2, kappa) of the final fit's residuals."""
        m = sum(r.size for r in best.residuals) + sum(
            r.size for r in best.strain_residuals if r is not None)
        ident = best.identifiability
        rank = int(np.sum(ident.relative_singular_values >= ident.rcond))
        dof = degrees_of_freedom(m, rank)
        s2 = residual_variance(2.0 * best.cost, dof)
        segments = list(best.residuals) + [r for r in best.strain_residuals if r is not None]
        kappa = autocorrelation_factor(segments)
        self.notes.append(
            f"residual variance s^2 = 2 cost/(m - r) = {s2:.3g} (m = {m}, r = {rank}); "
            f"integrated autocorrelation kappa = {kappa:.3g} inflates every interval by "
            "sqrt(kappa)"
        )
        return dof, s2, kappa

    def optimization_noise(self, first: FitResult, best: FitResult,
                           points: dict[str, list[ProfilePoint]], threshold: float) -> float:
        """How far in cost a refit of this kind can stall above a better point [1].

        The first fit vs the profile's re-polish; the staircase roughness itself (the
        projected cost at shape changes of 0.3 %, ten times below the widths'
        resolution, so a smooth cost would move by ~1 % of the threshold, jumps by as
        much as a lucky minimum lies below the smooth envelope that the profile points
        sample); and where a profile falls again walking outwards (a true profile
        cannot: the drop is a refit that stalled higher nearer the estimate).
        """
        stall = max(0.0, first.cost - best.cost)
        rng = np.random.default_rng(0)
        jitter = 0.0
        for _ in range(JITTER_PROBES):
            shape = {n: best.all_values[n] * (1.0 + JITTER_STEP * rng.choice([-1.0, 1.0]))
                     if n in self.shape_free else best.all_values[n] for n in HEM_SHAPE_NAMES}
            jitter = max(jitter, abs(self.vp.project(shape).cost - best.cost))
        self.nfev += JITTER_PROBES
        stall = max(stall, jitter)
        for pname, pts in points.items():
            est = best.values[pname]
            for side in (1.0, -1.0):
                rises = [c - best.cost for v, c, _ in sorted(pts, key=lambda t: side * t[0])
                         if side * (v - est) > 0]
                for j in range(1, len(rises)):
                    stall = max(stall, max(rises[:j]) - rises[j])
        if stall > 0:
            self.notes.append(
                f"optimization noise: refits stall up to {stall:.3g} in cost above better "
                f"points (first fit vs re-polish, non-monotone profile, cost jitter "
                f"{jitter:.3g} at 0.3 % shape changes; {stall / threshold:.3g} times the "
                "95 % threshold); the profile admits a value whose refit rises by less than "
                "threshold + this stall"
            )
        return stall

    def build_profiles(self, best: FitResult, points: dict[str, list[ProfilePoint]],
                       threshold: float, scale: float) -> dict[str, Profile]:
        """The profile intervals, each stated in the notes."""
        profiles: dict[str, Profile] = {}
        for pname, pts in points.items():
            est = best.values[pname]
            lo, hi = profile_interval(est, [(v, c - best.cost) for v, c, _ in pts], scale)
            profiles[pname] = Profile(pname, np.array([p[0] for p in pts]),
                                      np.array([p[1] for p in pts]), threshold, lo, hi)
            tried = ", ".join(f"{v:.4g}: {c - best.cost:+.3g}" for v, c, _ in sorted(pts))
            self.notes.append(
                f"profile likelihood of {pname} ({len(pts)} refits, {pname}: cost rise = "
                f"{tried}); 95 % rule: rise <= 0.5 chi2_1(0.95) s^2 kappa = {threshold:.3g}; "
                "interval "
                + (f"[{lo:.4g}, {hi:.4g}]" if hi is not None
                   else f"[{lo:.4g}, >{max(p[0] for p in pts):.4g}]")
                + (" (one-sided: the profile stays below the threshold down to 0)"
                   if lo == 0.0 else "")
            )
        return profiles

    # -- step 3: resolution check and the intervals of every quantity --------------------
    def derived(self, quadrature: QuadratureSettings, values: dict[str, float]
                ) -> dict[str, float]:
        """Reported quantities of a set of observable values: the fitted ones, C/eta, C*M_R."""
        p = hem_observable_parameters(self.base, values, quadrature)
        return {**values, "C/eta": p.density_scale / p.reciprocal_slope,
                "C*M_R": p.density_scale * p.remanence}

    def resolution_shifts(self, best: FitResult, profiles: dict[str, Profile]
                          ) -> dict[str, float]:
        """|shift| of every quantity when refitted at a second quadrature [SI]."""
        fs, quad = self.fs, self.quad
        if not fs.resolution_check > 0:
            return {}
        ppp = quad.points_per_panel

        def other(n: int) -> int:
            k = max(ppp, int(round(fs.resolution_check * n / ppp)) * ppp)
            return k if k != n else n + ppp

        q2 = replace(quad, coercive_points=other(quad.coercive_points),
                     interaction_points=other(quad.interaction_points))
        free = [n for n in self.names if n not in profiles]
        pinned = {n: best.values[n] for n in profiles}
        vp2 = HEMVariableProjection(self.base, q2, self.experiments, use_strain=self.use_strain,
                                    strain_weight=fs.strain_weight, fixed=self.amp_fixed)
        start2 = vp2.refine(best.values, [n for n in self.shape_free if n not in pinned],
                            {n: 0.1 for n in self.shape_free})
        self.nfev += vp2.nfev
        r2 = self.fit_at(start2.values, free, pinned, quadrature=q2, aux=True)
        if r2 is None:
            raise FitError(f"the resolution-check refit at {q2.coercive_points}x"
                           f"{q2.interaction_points} quadrature did not converge; set "
                           "fit.resolution_check: 0 or raise fit.max_nfev")
        self.nfev += r2.nfev
        d1 = self.derived(quad, best.all_values)
        d2 = self.derived(q2, {**self.fixed, **r2.values, **pinned})
        shifts = {k: abs(d2[k] - d1[k]) for k in d1 if k not in profiles}
        self.notes.append(
            f"discretization/optimization check: refit at {q2.coercive_points}x"
            f"{q2.interaction_points} quadrature; relative shifts "
            + ", ".join(f"{k} {shifts[k] / abs(d1[k]):.2g}" for k in shifts)
            + " are added in quadrature to the Jacobian half-widths"
        )
        return shifts

    def gradients(self, best: FitResult, profiles: dict[str, Profile]
                  ) -> tuple[dict[str, float], dict[str, np.ndarray]]:
        """Every quantity at the fit and its central-difference gradient in z."""
        z_names = [p.name for p in best.parameters]
        z_hat = np.array([p.to_z(best.values[p.name]) for p in best.parameters])
        q_hat = self.derived(self.quad, best.all_values)

        def q_at(z: np.ndarray) -> dict[str, float]:
            vals = {p.name: p.from_z(float(zi))
                    for p, zi in zip(best.parameters, z, strict=True)}
            return self.derived(self.quad, {**best.fixed, **vals})

        grads = {k: np.zeros(len(z_names)) for k in q_hat}
        for j in range(len(z_names)):
            if z_names[j] in profiles:
                continue  # its uncertainty enters through the profile envelope
            h = 1e-4
            zp, zm = z_hat.copy(), z_hat.copy()
            zp[j] += h
            zm[j] -= h
            qp, qm = q_at(zp), q_at(zm)
            for k in q_hat:
                grads[k][j] = (qp[k] - qm[k]) / (2 * h)
        return q_hat, grads

    def profile_envelope(self, key: str, value: float, profiles: dict[str, Profile],
                         points: dict[str, list[ProfilePoint]]) -> float:
        """Spread of ``key`` over the profile refits its profiled parameters admit [SI]."""
        env = 0.0
        for pname, pr in profiles.items():
            lo_p, hi_p = pr.lower, math.inf if pr.upper is None else pr.upper
            for v, _, vals in points[pname]:
                if lo_p <= v <= hi_p:
                    qv = self.derived(self.quad, {**self.fixed, **vals, pname: v})[key]
                    env = max(env, abs(qv - value))
        return env

    def symbols(self, p: HEMParameters, half_widths: dict[str, float | None],
                reasons: dict[str, str]) -> tuple[dict, dict]:
        """Paper symbol -> value of ``p``, and -> half-width or None (reasons added)."""
        base = self.base
        symbols = {sym: float(getattr(p, fld)) for sym, fld in HEM_SYMBOL_FIELDS.items()}
        if base.coercive_density == "lognormal":
            symbols["b"] = float(p.coercive_log_spread)
        conf: dict[str, float | None] = {}
        for sym in symbols:
            if sym in ("C", "M_R", "eta"):
                conf[sym] = None
                reasons[sym] = (f"not identifiable on its own: only chi, M_irr (and C/eta, "
                                f"C*M_R) are; eta held at the reference "
                                f"{base.reciprocal_slope:g}")
            elif sym in self.fixed:
                conf[sym] = None
                reasons[sym] = (f"held at the reference {self.fixed[sym]:.4g}" +
                                (" (no strain data fitted)"
                                 if sym == "zeta" and not self.use_strain
                                 else " (fit.hold_if_weak)"))
            else:
                conf[sym] = half_widths.get(sym)
        return symbols, conf

    def weak_directions(self, best: FitResult, profiles: dict[str, Profile]) -> list[dict]:
        """The final fit's poorly determined Jacobian directions, each stated in the notes."""
        fs = self.fs
        ident = best.identifiability
        self.notes.append(
            "Jacobian SVD at the final fit (coordinates ln p of "
            + ", ".join(p_.name for p_ in best.parameters) + "): relative singular values "
            + ", ".join(f"{v:.2g}" for v in ident.relative_singular_values)
            + f"; below rcond {ident.rcond:g} a direction is not identifiable (dropped from "
            f"the covariance), below fit.weak_threshold {fs.weak_threshold:g} poorly "
            "determined"
        )
        weak: list[dict] = []
        for d in best.weak_directions(max(fs.weak_threshold, ident.rcond)):
            loaders = [n for n, v in d.loadings.items() if abs(v) > LOADING_THRESHOLD]
            status = ("not identifiable" if d.relative_singular_value < ident.rcond
                      else "poorly determined")
            covered = [n for n in loaders if n in profiles]
            weak.append({"relative_singular_value": d.relative_singular_value,
                         "combination": d.combination, "loadings": d.loadings,
                         "status": status, "parameters": loaders})
            if status == "not identifiable":
                what = (f"not identifiable (relative singular value "
                        f"{d.relative_singular_value:.2g} < rcond {ident.rcond:g}): the data "
                        f"do not determine {d.combination}; the direction is dropped from "
                        "the covariance")
            else:
                what = (f"poorly determined (relative singular value "
                        f"{d.relative_singular_value:.2g} < fit.weak_threshold "
                        f"{fs.weak_threshold:g}): {d.combination}")
            self.notes.append(
                f"direction {what}; it loads on {', '.join(loaders)}"
                + (f"; the uncertainty along it is carried by the profile interval of "
                   f"{', '.join(covered)}" if covered else "")
            )
        return weak


def _quantity_report(proc: _Procedure, best: FitResult, profiles: dict[str, Profile],
                     points: dict[str, list[ProfilePoint]], shifts: dict[str, float],
                     kappa: float, dof: int):
    """(estimates, half-widths, intervals, one-sided bounds, reasons) of every quantity.

    A profiled quantity is reported from its profile
    (:func:`~hystctl.fitting.intervals.profile_report`); any other by the
    kappa-inflated delta method, with the resolution shift added in quadrature and
    the profile envelope linearly, and the positive-interval rule applied last.
    """
    q_hat, grads = proc.gradients(best, profiles)
    cov = kappa * best.covariance
    intervals: dict[str, tuple[float, float | None] | None] = {}
    one_sided: dict[str, dict[str, float | None]] = {}
    half_widths: dict[str, float | None] = {}
    reasons: dict[str, str] = {}
    for k, value in q_hat.items():
        if k in profiles:
            intervals[k], bound, half_widths[k], why = profile_report(k, value, profiles[k])
            if bound is not None:
                one_sided[k] = bound
            if why is not None:
                reasons[k] = why
            continue
        if k in best.confidence and best.confidence[k] is None:
            half_widths[k] = None
            intervals[k] = None
            reasons[k] = best.reasons.get(k, "not identifiable")
            continue
        half = delta_half_width(grads[k], cov, dof)
        half = math.hypot(half, shifts.get(k, 0.0))
        half += proc.profile_envelope(k, value, profiles, points)
        why = positive_interval_reason(value, half)
        if why is not None:
            half_widths[k] = None
            intervals[k] = None
            reasons[k] = why
            proc.notes.append(f"{k}: {why}; it is left out of the identifiable quantities")
            continue
        half_widths[k] = half
        intervals[k] = (value - half, value + half)
    return q_hat, half_widths, intervals, one_sided, reasons


def fit_hem(base: HEMParameters, quadrature: QuadratureSettings, settings: FitSettings,
            experiments: list[Experiment]) -> HEMFit:
    """Fit (14) to ``experiments`` with intervals for every reported quantity.

    ``base`` gives eta (held), the density kind and the values a held parameter takes.

    Raises
    ------
    FitError
        If no density shape fits, or a least-squares run (the first fit, a
        re-polish or the resolution check) does not converge.
    """
    proc = _Procedure(base, quadrature, settings, list(experiments))
    start, sweep = proc.global_search()
    first = proc.fit_at(start.values, proc.names, {})
    proc.nfev = first.nfev + proc.vp.nfev
    best, points = proc.profile_all(first, sweep)
    dof, s2, kappa = proc.residual_statistics(best)
    threshold = 0.5 * s2 * kappa * chi2_quantile()
    stall = proc.optimization_noise(first, best, points, threshold)
    scale = (threshold + stall) / chi2_quantile()
    profiles = proc.build_profiles(best, points, threshold + stall, scale)
    shifts = proc.resolution_shifts(best, profiles)
    q_hat, half_widths, intervals, one_sided, reasons = _quantity_report(
        proc, best, profiles, points, shifts, kappa, dof)
    model = best.model()
    symbols, conf = proc.symbols(model.params, half_widths, reasons)
    weak = proc.weak_directions(best, profiles)
    return HEMFit(best=best, first=first, model=model, parameters=model.params,
                  symbols=symbols, confidence=conf,
                  estimates=q_hat, half_widths=half_widths, intervals=intervals,
                  one_sided=one_sided, reasons=reasons, held=proc.held, fixed=proc.fixed,
                  profiles=profiles, kappa=kappa, nfev=proc.nfev, weak_directions=weak,
                  use_strain=proc.use_strain, notes=proc.notes)
