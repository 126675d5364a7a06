"""The settings of a diagnosis (config section ``diagnose``).

:class:`DiagnosisSettings` holds the held-out patterns, the causes tested, the
quadrature of the fits, and every threshold of the nomination and the gates;
:data:`GENERIC_FINGERPRINTS` names the fingerprints that keep the higher
nomination bar (:meth:`DiagnosisSettings.nomination_bar`).  Input: keyword values
(checked in ``__post_init__``, ConfigError on a bad one); output: the frozen
settings every stage reads.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hystctl.diagnosis.catalogue import CANDIDATES, CATALOGUE
from hystctl.diagnosis.statistics import DIFFERENCE_RHO_CLIP
from hystctl.errors import ConfigError
from hystctl.models.parameters import QuadratureSettings

#: Fingerprints that any better-fitting loop reduces; they nominate a cause but do
#: not tell confusable causes apart.
GENERIC_FINGERPRINTS = frozenset(c.name for c in CATALOGUE.values() if c.generic_fingerprint)


@dataclass(frozen=True)
class DiagnosisSettings:
    """Settings of ``hystctl diagnose`` (config section ``diagnose``).

    Attributes
    ----------
    holdout : list of str
        Glob patterns of held-out files (matched against file name, stem and
        experiment name; a pattern with a '/' against the end of the file's path,
        part by part); empty for the default rule [-].
    causes : list of str
        Causes to test, from the catalogue [-]; without ``density_shape`` the
        leave-one-loop-out static validation (half of a diagnosis's time) is skipped.
    quadrature_points : int
        Relays per density axis of the diagnosis fits (multiple of 8) [-].
    nominate_z : float
        Fingerprint above which a cause is nominated and refitted [1]; only a
        refit, the held-out gates decide.  Below 3 because correlated (AR(1)) noise
        shrinks n_eff and with it a moderate effect's fingerprint (docs/diagnosis.md).
    nominate_z_generic : float
        The same for the generic fingerprints (:data:`GENERIC_FINGERPRINTS`: static
        structure, mean residual) [1].  They respond to any misfit of the base loop,
        including a base fit stuck in a poor minimum, so they keep a higher bar
        (docs/diagnosis.md).
    fingerprint_floor : float
        A fingerprint below this after the refit counts as gone [1].
    holdout_z : float
        Required z of the paired held-out improvement [1].
    min_gain : float
        Required relative reduction of the held-out RMSE, a small floor [1]; the
        noise-floor test is ``holdout_z`` (the MSE reduction in units of the
        sampling error of the held-out MSE, n_eff-corrected, per channel changed).
    bic_margin : float
        Required BIC drop (effective sample size) on the training files [1].
    fingerprint_fraction : float
        The fingerprint must fall below this fraction of its base value (or below
        ``fingerprint_floor`` when it started above it; :func:`~.gates.fingerprint_gone`)
        once the extension is fitted [1].
    max_nfev : int
        Evaluation budget of each least-squares fit [-].
    base_starts : int
        Starting points of the base fit, 1 to 3 (see :func:`~.base.base_starts`) [-].
    restarts : int
        Most restarts of the best fit from its own solution (base and every
        extension alike), while each lowers the cost by more than 0.1 %.  The relay
        staircase makes least squares stop early on flat steps; a restart resets
        the trust region.  The thermal refit, the most expensive, gets at most one [-].
    lognormal_log_spreads : list of float
        Extra starts of the lognormal refit (besides the moment-matched one): b of
        (10) at the fitted normal's mean coercive field [1].  They span 0.3-1.1 so
        that wide lognormal densities are not refitted in a local minimum at a small
        b (docs/diagnosis.md).  The same b values make the global fallback starts
        from the data alone (:func:`~hystctl.diagnosis.catalogue.global_lognormal_starts`)
        when the mapped starts end above the base's cost.
    misfit_rho : float
        The *misfit-dominated* regime holds when the noise's lag-1 coefficient from
        the residual's differences (:func:`~hystctl.diagnosis.statistics.difference_noise`)
        reaches this clip (the residual is smooth even from one sample to the next,
        so no noise floor can be measured) [1] ...
    misfit_ratio : float
        ... and the base model's held-out M residual is at least this many times that
        (upper-bound) noise estimate [1]: 1.5 means more than 55 % of its variance is
        misfit even if the noise were as large as its upper bound.  Then every
        n_eff-based test is void (n_eff falls to a few samples per loop), so every
        testable cause is refitted and one is accepted on a *material* held-out gain
        instead: ...
    misfit_gain : float
        ... at least this relative held-out RMSE gain, with every held-out file
        improved, the BIC not worse, the fingerprint gate and a plausible parameter
        [1].  The default is several times the largest held-out gain of any nominated
        candidate on the null sets of the sweep (docs/diagnosis.md).
    symmetric_density : bool
        Tie the general density's weights at (H_c, H_e) and (H_c, -H_e), the Preisach
        symmetry of a material without a bias field (``DensitySettings.symmetric``),
        in the ``density_shape`` candidate and the static validation: the density can
        then no longer carry a sensor offset.  On by default since 2026-12-24: with the
        held-out rule, the free density's relays that switch only at the largest fields
        carried the offset of JA and Bouc-Wen offset sets and of a HEM dynamic loss with
        an offset; tied, the offset is the offset cause's (docs/diagnosis.md) [-].
    """

    holdout: list[str] = field(default_factory=list)
    causes: list[str] = field(default_factory=lambda: list(CANDIDATES))
    quadrature_points: int = 64
    nominate_z: float = 2.0
    nominate_z_generic: float = 3.0
    fingerprint_floor: float = 4.0
    holdout_z: float = 3.0
    min_gain: float = 0.02
    bic_margin: float = 10.0
    fingerprint_fraction: float = 0.5
    max_nfev: int = 300
    base_starts: int = 3
    restarts: int = 3
    lognormal_log_spreads: list[float] = field(
        default_factory=lambda: [0.3, 0.55, 0.8, 1.1])
    misfit_rho: float = 0.95
    misfit_ratio: float = 1.5
    misfit_gain: float = 0.25
    symmetric_density: bool = True

    def __post_init__(self) -> None:
        self._check_causes_and_counts()
        self._check_misfit_and_spreads()

    def _check_causes_and_counts(self) -> None:
        """The causes, the quadrature, the positive bars and the start counts."""
        bad = [c for c in self.causes if c not in CATALOGUE]
        if bad:
            raise ConfigError(
                f"DiagnosisSettings.causes: unknown cause(s) {bad}; use some of "
                f"{', '.join(CANDIDATES)}"
            )
        if self.quadrature_points < 8 or self.quadrature_points % 8:
            raise ConfigError(
                f"DiagnosisSettings.quadrature_points = {self.quadrature_points} must be a "
                "multiple of 8, at least 8"
            )
        for name in ("nominate_z", "nominate_z_generic", "fingerprint_floor", "holdout_z",
                     "bic_margin", "max_nfev"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"DiagnosisSettings.{name} must be positive")
        if not 0 <= self.min_gain < 1:
            raise ConfigError("DiagnosisSettings.min_gain must be in [0, 1)")
        if self.restarts < 0:
            raise ConfigError("DiagnosisSettings.restarts must be >= 0")
        if not 1 <= self.base_starts <= 3:
            raise ConfigError("DiagnosisSettings.base_starts must be 1, 2 or 3")

    def _check_misfit_and_spreads(self) -> None:
        """The misfit estimator's keys, the lognormal spreads and the fingerprint share."""
        if not 0 < self.misfit_rho <= DIFFERENCE_RHO_CLIP:
            raise ConfigError(f"DiagnosisSettings.misfit_rho must be in "
                              f"(0, {DIFFERENCE_RHO_CLIP:g}] ({DIFFERENCE_RHO_CLIP:g} is the "
                              "clip of the difference estimator)")
        if not self.misfit_ratio > 1 or not 0 < self.misfit_gain < 1:
            raise ConfigError("DiagnosisSettings: need misfit_ratio > 1 and 0 < misfit_gain < 1")
        if self.lognormal_log_spreads and min(self.lognormal_log_spreads) <= 0:
            raise ConfigError("DiagnosisSettings.lognormal_log_spreads: give positive b "
                              "values, e.g. [0.3, 0.55]")
        if not 0 < self.fingerprint_fraction <= 1:
            raise ConfigError(f"DiagnosisSettings.fingerprint_fraction = "
                              f"{self.fingerprint_fraction!r} must be in (0, 1], e.g. 0.5")

    def nomination_bar(self, cause: str) -> float:
        """Fingerprint above which ``cause`` is nominated (generic ones: the higher bar) [1]."""
        return self.nominate_z_generic if cause in GENERIC_FINGERPRINTS else self.nominate_z

    @property
    def quadrature(self) -> QuadratureSettings:
        n = self.quadrature_points
        return QuadratureSettings(n, n, 8, 4.0)
