"""Model-based feedforward of the known milling reference through the inverse of (21).

The milling trajectory is known in advance, so the command can lead it: with the
transducer model P(s) = varsigma / (s^2 + c s + k) of (21), the plant input that makes
the nominal plant follow r exactly is

.. math:: u_{ff} = P^{-1} r = (\\ddot r + c \\dot r + k r) / \\varsigma.

u_ff is added to the feedback command u [A/m], a demanded change of M about the bias,
so in case ii it passes through the inverse filter like the feedback part (case i:
v = u; case iii: the linear scale factor, which leaves the hysteresis in).  The
feedback then corrects only the remainder (the inversion error d, the model error,
the sensor tone), and reference tracking no longer needs |S| small at the stroke
frequency.  The feedforward is outside the loop: it changes neither stability nor the
margins of the feedback loop.

Discretization and preview.  The loop holds u over each control sample (ZOH), which
acts on the plant like a half-sample delay, so u_ff at t_k is P^{-1} r evaluated at
the middle of the sample, t_k + dt/2, with central differences of step dt: it reads
the reference up to t_k + 1.5 dt (:data:`PREVIEW_SAMPLES`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hystctl.errors import SynthesisError
from hystctl.transducer import TransducerParameters

#: How far ahead of t_k the feedforward reads the reference [control samples].
PREVIEW_SAMPLES = 1.5


@dataclass(frozen=True)
class PlantInverseFeedforward:
    """u_ff = P^{-1} r of the transducer model (21) the design used.

    Attributes
    ----------
    gain : float
        varsigma of (21) [m/s^2 per A/m].
    damping : float
        c of (21) [1/s].
    stiffness : float
        k of (21) [1/s^2].
    """

    gain: float
    damping: float
    stiffness: float

    def __post_init__(self) -> None:
        for name in ("gain", "damping", "stiffness"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise SynthesisError(f"feedforward {name} = {value!r} must be a positive "
                                     "finite number (a coefficient of (21))")

    @classmethod
    def of(cls, transducer: TransducerParameters) -> PlantInverseFeedforward:
        """The feedforward of the transducer model ``transducer``."""
        return cls(float(transducer.gain), float(transducer.damping),
                   float(transducer.stiffness))

    @property
    def preview_samples(self) -> float:
        """How far ahead of each sample the reference is read [control samples]."""
        return PREVIEW_SAMPLES

    def signal(self, reference: Callable[[np.ndarray], np.ndarray], t: np.ndarray,
               dt: float) -> np.ndarray:
        """u_ff [A/m] at the sample times ``t`` [s] of a loop sampled every ``dt`` [s]."""
        t = np.asarray(t, dtype=float)
        mid = t + 0.5 * dt
        r_minus, r_mid, r_plus = reference(mid - dt), reference(mid), reference(mid + dt)
        velocity = (r_plus - r_minus) / (2.0 * dt)
        acceleration = (r_plus - 2.0 * r_mid + r_minus) / (dt * dt)
        return (acceleration + self.damping * velocity + self.stiffness * r_mid) / self.gain
