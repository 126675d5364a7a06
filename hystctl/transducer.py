"""The lumped transducer model (21): tip displacement driven by magnetization.

.. math:: \\ddot y(t) + c\\,\\dot y(t) + k\\,y(t) = \\varsigma\\,M(t)          # (21)

The parameter values are the paper's fit to the Terfenol-D data of its Figure 2
(Section 2.3): :math:`c = 7.8899\\times10^3`, :math:`k = 6.4251\\times10^7`,
:math:`\\varsigma = 1.3724\\times10^{-2}`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hystctl.errors import ConfigError


@dataclass(frozen=True)
class TransducerParameters:
    """Coefficients of the linearized transducer model (21).

    Attributes
    ----------
    damping : float
        :math:`\\hat c`, damping coefficient per unit mass [1/s].
    stiffness : float
        :math:`\\hat k`, stiffness per unit mass [1/s^2].
    gain : float
        :math:`\\hat\\varsigma`, magnetization-to-acceleration gain [m s^-2 per A/m].

    Examples
    --------
    >>> import math
    >>> from hystctl import TransducerParameters
    >>> rod = TransducerParameters()  # the paper's fit, Section 2.3
    >>> hz = rod.natural_frequency / (2.0 * math.pi)
    >>> print(f"{hz:.0f} Hz, damping ratio {rod.damping_ratio:.2f}")
    1276 Hz, damping ratio 0.49
    """

    damping: float = 7.8899e3
    stiffness: float = 6.4251e7
    gain: float = 1.3724e-2

    def __post_init__(self) -> None:
        for name in ("damping", "stiffness", "gain"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(
                    f"transducer.{name} = {value!r} must be a positive finite number "
                    "(the paper's values are damping 7.8899e3 1/s, stiffness 6.4251e7 1/s^2, "
                    "gain 1.3724e-2 m s^-2 per A/m)"
                )

    # Paper symbols, for formulas that mirror (21).
    @property
    def c(self) -> float:
        """Damping :math:`\\hat c` [1/s]."""
        return self.damping

    @property
    def k(self) -> float:
        """Stiffness :math:`\\hat k` [1/s^2]."""
        return self.stiffness

    @property
    def varsigma(self) -> float:
        """Gain :math:`\\hat\\varsigma` [m s^-2 per A/m]."""
        return self.gain

    @property
    def natural_frequency(self) -> float:
        """Undamped natural frequency :math:`\\omega_n = \\sqrt{k}` [rad/s]."""
        return math.sqrt(self.stiffness)

    @property
    def damping_ratio(self) -> float:
        """Damping ratio :math:`c / (2\\omega_n)` [1]."""
        return self.damping / (2.0 * self.natural_frequency)

    @property
    def static_gain(self) -> float:
        """DC gain :math:`\\varsigma / k` from M to y [m per A/m]."""
        return self.gain / self.stiffness

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """State-space matrices (A, B, C, D) of (21), input M [A/m], output y [m].

        The state is :math:`x = [y,\\ \\dot y/\\omega_n]` (both [m]), which keeps
        every entry of A near :math:`\\omega_n` instead of spreading them over
        :math:`1 \\ldots k`; the transfer function is the same
        :math:`\\varsigma / (s^2 + c s + k)`.

        Returns
        -------
        A : ndarray, shape (2, 2)  [1/s]
        B : ndarray, shape (2, 1)  [m s^-1 per A/m]
        C : ndarray, shape (1, 2)  [1]
        D : ndarray, shape (1, 1)  [m per A/m], zero
        """
        wn = self.natural_frequency
        A = np.array([[0.0, wn], [-wn, -self.damping]])  # (21), x2 = y'/wn
        B = np.array([[0.0], [self.gain / wn]])
        C = np.array([[1.0, 0.0]])
        D = np.zeros((1, 1))
        return A, B, C, D

    def frequency_response(self, frequency: np.ndarray) -> np.ndarray:
        """Complex gain :math:`P(j\\omega) = \\varsigma/(-\\omega^2 + j c\\omega + k)` [m per A/m].

        Parameters
        ----------
        frequency : ndarray
            Frequencies [Hz].
        """
        s = 2j * np.pi * np.asarray(frequency, dtype=float)
        return self.gain / (s * s + self.damping * s + self.stiffness)  # (21)


#: The paper's fitted transducer (Section 2.3, after (21)).
PAPER_TRANSDUCER = TransducerParameters()
