"""The milling reference trajectory of Figure 1b.

The cutting head rests, is ramped to a position adjacent to the part, held
there, and then follows the periodic milling stroke (Section 3.1 and
Section 4).  Section 4 gives the reference "magnitude" as 1e-4 m (the 60 Hz,
5e-6 m sensor noise is "5 % of the reference") and a 1 Hz stroke.  Here the
stroke is a sine of peak-to-peak ``stroke`` about the hold position, and the
default hold position is half the stroke, so r spans [0, 1e-4] m: the head
starts at y = 0 with no coil field, as in the discussion of Figure 16.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hystctl.errors import ConfigError


@dataclass(frozen=True)
class ReferenceTrajectory:
    """Timings and amplitudes of the Figure 1b reference r(t).

    Attributes
    ----------
    ramp_start : float
        End of the rest phase and start of the ramp [s].
    ramp_end : float
        End of the ramp; the head is adjacent to the part and held [s].
    milling_start : float
        End of the hold and start of the periodic milling stroke [s].
    end_time : float
        End of the simulated horizon [s].
    hold_position : float
        Position of the head during the hold, the centre of the stroke [m].
    stroke : float
        Peak-to-peak milling stroke; the paper's reference magnitude 1e-4 m [m].
    stroke_frequency : float
        Frequency of the periodic stroke; 1 Hz in Section 4, 50 Hz at 3000 rpm [Hz].
    """

    ramp_start: float = 0.1
    ramp_end: float = 0.5
    milling_start: float = 1.0
    end_time: float = 4.0
    hold_position: float = 5.0e-5
    stroke: float = 1.0e-4
    stroke_frequency: float = 1.0

    def __post_init__(self) -> None:
        for name in ("ramp_start", "ramp_end", "milling_start", "end_time", "hold_position",
                     "stroke", "stroke_frequency"):
            value = getattr(self, name)
            if not math.isfinite(value):
                raise ConfigError(f"ReferenceTrajectory.{name} = {value!r} must be finite")
        if self.ramp_start < 0.0:
            raise ConfigError(
                f"ReferenceTrajectory.ramp_start = {self.ramp_start} s is negative; "
                "timings start at t = 0"
            )
        order = [("ramp_start", "ramp_end", "<"), ("ramp_end", "milling_start", "<="),
                 ("milling_start", "end_time", "<")]
        for first, second, rel in order:
            a, b = getattr(self, first), getattr(self, second)
            if (a >= b) if rel == "<" else (a > b):
                raise ConfigError(
                    f"ReferenceTrajectory timings overlap: {first} = {a} s must be {rel} "
                    f"{second} = {b} s; order them ramp_start < ramp_end <= milling_start "
                    "< end_time"
                )
        if self.stroke <= 0.0 or self.stroke_frequency <= 0.0:
            raise ConfigError(
                "ReferenceTrajectory.stroke and stroke_frequency must be positive "
                f"(got {self.stroke} m, {self.stroke_frequency} Hz)"
            )
        if self.end_time <= self.milling_start + 1.0 / self.stroke_frequency:
            raise ConfigError(
                f"ReferenceTrajectory.end_time = {self.end_time} s leaves no milling after the "
                f"first period (milling_start + 1/stroke_frequency = "
                f"{self.milling_start + 1.0 / self.stroke_frequency} s); raise end_time"
            )
        if self.hold_position < 0.0:
            raise ConfigError(
                f"ReferenceTrajectory.hold_position = {self.hold_position} m must be >= 0"
            )

    @property
    def period(self) -> float:
        """Period of the milling stroke [s]."""
        return 1.0 / self.stroke_frequency

    @property
    def metrics_start(self) -> float:
        """Start of the metrics window: the milling phase after its first period [s]."""
        return self.milling_start + self.period

    @property
    def magnitude(self) -> float:
        """Largest |r| over the trajectory [m]."""
        return max(abs(self.hold_position + 0.5 * self.stroke),
                   abs(self.hold_position - 0.5 * self.stroke), self.hold_position)

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """r(t) [m] at times ``t`` [s]: rest, linear ramp, hold, sine stroke (Figure 1b)."""
        t = np.asarray(t, dtype=float)
        ramp = np.clip((t - self.ramp_start) / (self.ramp_end - self.ramp_start), 0.0, 1.0)
        r = self.hold_position * ramp
        milling = t >= self.milling_start
        phase = 2.0 * np.pi * self.stroke_frequency * (t[milling] - self.milling_start)
        r[milling] = self.hold_position + 0.5 * self.stroke * np.sin(phase)
        return r

    def phase_masks(self, t: np.ndarray) -> dict[str, np.ndarray]:
        """Boolean masks of the phases ``rest``, ``ramp``, ``hold``, ``milling``, ``metrics``."""
        t = np.asarray(t, dtype=float)
        return {
            "rest": t < self.ramp_start,
            "ramp": (t >= self.ramp_start) & (t < self.ramp_end),
            "hold": (t >= self.ramp_end) & (t < self.milling_start),
            "milling": t >= self.milling_start,
            "metrics": t >= self.metrics_start,
        }
