"""Parameters of the homogenized energy model, in SI units.

All parameter sets are frozen dataclasses; each field's unit is in brackets.
The named set :data:`TERFENOL_D` is the least-squares fit of Section 2.1 of the
paper ("Example - Model Validation"), reported there from reference [31]
(Smith, Dapino and Seelecke, J. Appl. Phys. 93(1), 2003,
doi:10.1063/1.1524312).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hystctl.errors import ConfigError

COERCIVE_DENSITIES = ("normal", "lognormal")
INITIAL_ORIENTATIONS = ("demagnetized", "positive", "negative")


def _require_positive(obj: object, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ConfigError(
                f"{type(obj).__name__}.{name} = {value!r} must be a positive finite number"
            )


@dataclass(frozen=True)
class HEMParameters:
    """Material parameters of the homogenized energy model (12)-(14).

    Attributes
    ----------
    coercive_field_mean : float
        Mean coercive field :math:`\\bar H_c` of the density (9) or (10) [A/m].
    remanence : float
        Local remanence :math:`M_R` of the relay kernel (7)-(8) [A/m].
    reciprocal_slope : float
        :math:`\\eta`, reciprocal of the reversible slope after switching [1].
    coercive_spread : float
        :math:`b` of the normal coercive density (9) [A^2/m^2].
    interaction_spread : float
        :math:`\\bar b` of the interaction density (11) [A^2/m^2].
    density_scale : float
        :math:`C = C_1 C_2` of (12) [m^2/A^2].
    magnetoelastic_coupling : float
        :math:`\\zeta` in the magnetostriction :math:`\\lambda = \\zeta M^2` [m^2/A^2].
    coercive_density : str
        ``"normal"`` for (9) or ``"lognormal"`` for (10) [-].
    coercive_log_spread : float
        Dimensionless :math:`b` of the lognormal density (10); unused for (9) [1].
    young_modulus : float
        :math:`Y^M`, Young's modulus at constant magnetization, used only when
        ``kernel_strain`` is nonzero in (7) [Pa].
    kernel_strain : float
        Strain :math:`\\varepsilon` in the kernel (7); 0 as in the paper [1].
    initial_orientation : str
        Relay state :math:`\\xi` before the first input: ``"demagnetized"``
        (AC-demagnetized, relays oriented along the sign of their interaction
        field), ``"positive"`` or ``"negative"`` [-].

    Examples
    --------
    >>> from hystctl import HEMParameters
    >>> soft = HEMParameters(coercive_field_mean=150.0)  # the rest as Section 2.1
    >>> soft.coercive_field_mean, soft.reciprocal_slope
    (150.0, 14.0)
    >>> HEMParameters(coercive_density="cauchy")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    hystctl.errors.ConfigError: HEMParameters.coercive_density = 'cauchy'; use one of normal, ...
    """

    coercive_field_mean: float = 300.0
    remanence: float = 3.7e4
    reciprocal_slope: float = 14.0
    coercive_spread: float = 1.0e8
    interaction_spread: float = 8.0e8
    density_scale: float = 2.52e-8
    magnetoelastic_coupling: float = 4.5e-15
    coercive_density: str = "normal"
    coercive_log_spread: float = 0.5
    young_modulus: float = 3.0e10
    kernel_strain: float = 0.0
    initial_orientation: str = "demagnetized"

    def __post_init__(self) -> None:
        _require_positive(
            self,
            "coercive_field_mean",
            "remanence",
            "reciprocal_slope",
            "coercive_spread",
            "interaction_spread",
            "density_scale",
            "magnetoelastic_coupling",
            "coercive_log_spread",
            "young_modulus",
        )
        if self.coercive_density not in COERCIVE_DENSITIES:
            raise ConfigError(
                f"HEMParameters.coercive_density = {self.coercive_density!r}; "
                f"use one of {', '.join(COERCIVE_DENSITIES)}"
            )
        if self.initial_orientation not in INITIAL_ORIENTATIONS:
            raise ConfigError(
                f"HEMParameters.initial_orientation = {self.initial_orientation!r}; "
                f"use one of {', '.join(INITIAL_ORIENTATIONS)}"
            )
        if not math.isfinite(self.kernel_strain):
            raise ConfigError("HEMParameters.kernel_strain must be finite")
        if self.effective_reciprocal_slope <= 0:
            raise ConfigError(
                "HEMParameters: eta - 2 Y^M zeta epsilon must be positive in (7); "
                "reduce kernel_strain"
            )

    @property
    def effective_reciprocal_slope(self) -> float:
        """:math:`\\eta - 2 Y^M \\zeta \\varepsilon` of (7) [1]."""
        return (
            self.reciprocal_slope
            - 2.0 * self.young_modulus * self.magnetoelastic_coupling * self.kernel_strain
        )


@dataclass(frozen=True)
class QuadratureSettings:
    """Truncated-domain composite Gauss-Legendre quadrature for (14).

    Attributes
    ----------
    coercive_points : int
        Number of abscissas :math:`N_i` over the coercive field [-].
    interaction_points : int
        Number of abscissas :math:`N_j` over the interaction field [-].
    points_per_panel : int
        Gauss-Legendre points in each panel of the composite rule [-].
    truncation : float
        Half-width of each truncated domain in standard deviations of its
        density (for (9) and (11) the standard deviation is sqrt(b/2)) [1].

    Examples
    --------
    >>> from hystctl import QuadratureSettings
    >>> quick = QuadratureSettings(coercive_points=16, interaction_points=16)
    >>> quick.points_per_panel, quick.truncation
    (8, 4.0)
    """

    coercive_points: int = 32
    interaction_points: int = 32
    points_per_panel: int = 8
    truncation: float = 4.0

    def __post_init__(self) -> None:
        for name in ("coercive_points", "interaction_points", "points_per_panel"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ConfigError(f"QuadratureSettings.{name} = {value!r} must be an integer >= 1")
        for name in ("coercive_points", "interaction_points"):
            if getattr(self, name) % self.points_per_panel:
                raise ConfigError(
                    f"QuadratureSettings.{name} = {getattr(self, name)} must be a multiple of "
                    f"points_per_panel = {self.points_per_panel}"
                )
        _require_positive(self, "truncation")


#: Terfenol-D, Section 2.1 of the paper ("Example - Model Validation"): least-squares
#: fit to the high-drive 1 Hz data of Dapino et al. (paper ref. [6]).
TERFENOL_D = HEMParameters(
    coercive_field_mean=300.0,
    remanence=3.7e4,
    reciprocal_slope=14.0,
    coercive_spread=1.0e8,
    interaction_spread=8.0e8,
    density_scale=2.52e-8,
    magnetoelastic_coupling=4.5e-15,
)

#: Named parameter sets with their citation.
PARAMETER_SETS: dict[str, tuple[HEMParameters, str]] = {
    "terfenol-d": (
        TERFENOL_D,
        "Smith & Nealis, Section 2.1 'Example - Model Validation' (fit reported from "
        "Smith, Dapino & Seelecke 2003, doi:10.1063/1.1524312)",
    ),
}

#: Paper symbols of the fitted parameters, as used in JSON summaries.
PAPER_SYMBOLS: dict[str, str] = {
    "coercive_field_mean": "Hc_bar",
    "remanence": "M_R",
    "reciprocal_slope": "eta",
    "coercive_spread": "b",
    "interaction_spread": "b_bar",
    "density_scale": "C",
    "magnetoelastic_coupling": "zeta",
}


def parameter_set(name: str) -> HEMParameters:
    """Return a named parameter set, e.g. ``parameter_set("terfenol-d")``.

    Parameters
    ----------
    name : str
        A key of :data:`PARAMETER_SETS`, in any case [-].

    Returns
    -------
    HEMParameters
        The set, as its citation in :data:`PARAMETER_SETS` gives it [SI].

    Raises
    ------
    ConfigError
        For an unknown name, listing the known ones.

    Examples
    --------
    >>> from hystctl import parameter_set
    >>> params = parameter_set("Terfenol-D")  # Section 2.1
    >>> params.coercive_field_mean, params.remanence
    (300.0, 37000.0)
    >>> parameter_set("galfenol")
    Traceback (most recent call last):
    ...
    hystctl.errors.ConfigError: unknown parameter set 'galfenol'; known sets: terfenol-d
    """
    try:
        return PARAMETER_SETS[name.lower()][0]
    except KeyError:
        raise ConfigError(
            f"unknown parameter set {name!r}; known sets: {', '.join(PARAMETER_SETS)}"
        ) from None

