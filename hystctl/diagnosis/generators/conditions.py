"""Measurement conditions of a real lab, applied to a generated record by every generator.

A generator computes the material's true response to the true field; what a lab
records differs in ways no hysteresis model should try to explain:

* **noise on the field channel** (the Hall probe or the current shunt): white, with a
  standard deviation of ``field_noise`` times the field's range (0.1-1 % is typical);
  the material saw the true field, so the noise is added after the simulation;
* **quantization** of every channel by an ADC of step ``quantization`` times the
  channel's range (a 16-bit converter over twice the range: about 3e-5);
* **slow drift** of the magnetization channel (integrator drift of a fluxmeter): a
  straight line over each file, from zero to ``drift`` times the M range, of random
  sign.

The noise of the magnetization and strain channels (white or AR(1)) is each
generator's own, as before; these conditions come on top.  Their random numbers are
drawn from a stream of their own (seeded by the generator's seed), so a record with
every condition at zero is bit for bit the record without them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hystctl.diagnosis.loops import ar1_noise
from hystctl.models.base import HysteresisModel

#: The sub-stream of the generator's seed that the conditions draw from [-].
CONDITIONS_STREAM = 7_001


@dataclass(frozen=True)
class LabConditions:
    """Measurement conditions on top of a generator's own channel noise.

    Attributes
    ----------
    field_noise : float
        Standard deviation of white noise on the field channel, as a fraction of the
        field's range [1].
    quantization : float
        ADC step of every channel as a fraction of its range; 0: none [1].
    drift : float
        Drift of the magnetization channel over each file, as a fraction of the M
        range (a line from zero, random sign); 0: none [1].
    """

    field_noise: float = 0.0
    quantization: float = 0.0
    drift: float = 0.0

    def __post_init__(self) -> None:
        for name, top in (("field_noise", 0.05), ("quantization", 0.05), ("drift", 0.5)):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)
                    and 0 <= value <= top):
                raise ValueError(f"{name} = {value!r}: give a fraction in [0, {top}]")

    @property
    def active(self) -> bool:
        """Whether any condition changes the record [-]."""
        return bool(self.field_noise or self.quantization or self.drift)


def conditions_rng(seed: int) -> np.random.Generator:
    """The random stream of the conditions for a generator seeded with ``seed``."""
    return np.random.default_rng([int(seed), CONDITIONS_STREAM])


def _quantized(x: np.ndarray, step: float) -> np.ndarray:
    return np.round(x / step) * step if step > 0 else x


def record(field: np.ndarray, magnetization: np.ndarray, strain: np.ndarray | None,
           conditions: LabConditions, rng: np.random.Generator,
           ranges: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray,
                                                        np.ndarray | None]:
    """What the lab records of one file: (H, M, strain) with ``conditions`` applied.

    ``field`` is the true field the material saw; ``magnetization`` and ``strain`` are
    already the generator's noisy channels; ``ranges`` are the (H, M, strain) ranges
    over the whole data set that the fractions refer to [A/m, A/m, 1].  Without any
    active condition the inputs come back unchanged (the same arrays).
    """
    if not conditions.active:
        return field, magnetization, strain
    h_range, m_range, s_range = ranges
    h = np.asarray(field, dtype=float)
    m = np.asarray(magnetization, dtype=float)
    n = h.size
    if conditions.field_noise > 0:
        h = h + conditions.field_noise * h_range * rng.standard_normal(n)
    if conditions.drift > 0:
        sign = 1.0 if rng.uniform() < 0.5 else -1.0
        m = m + sign * conditions.drift * m_range * np.linspace(0.0, 1.0, n)
    q = conditions.quantization
    h = _quantized(h, q * h_range)
    m = _quantized(m, q * m_range)
    s = None if strain is None else _quantized(np.asarray(strain, dtype=float), q * s_range)
    return h, m, s


def simulate(model: HysteresisModel, conds) -> list[tuple[np.ndarray, np.ndarray]]:
    """(M [A/m], strain [1]) of ``model`` along each condition's field and time: the
    clean record every generator computes before noise and lab conditions."""
    out = []
    for _, t, h, _, _ in conds:
        m = model.magnetization(h, t)
        out.append((m, np.asarray(model.strain(m))))
    return out


def channel_noise(rng: np.random.Generator, n: int, sigma: float, kind: str,
                  rho: float) -> np.ndarray:
    """The noise of a magnetization or strain channel: white (``kind`` ``"white"``) or
    stationary AR(1) with lag-1 coefficient ``rho`` (:func:`~hystctl.diagnosis.loops.ar1_noise`,
    the one coloured-noise generator), standard deviation ``sigma``."""
    return ar1_noise(rng, n, sigma, 0.0 if kind == "white" else rho)
