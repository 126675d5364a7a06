"""Measured (or synthetic) experiments as plain arrays: the numerics' view of a data file.

:mod:`hystctl.io.data` reads and writes the file format of
``docs/data-format.md`` into :class:`Experiment`; everything downstream (fitting,
diagnosis, figures) works on these objects, so synthetic and real data take the
same path.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

MU0 = 4e-7 * np.pi
"""Vacuum permeability [H/m] (the value the data format's M = B/mu0 - H uses)."""


@dataclass(frozen=True)
class Experiment:
    """One experiment: a field history and the measured response.

    Attributes
    ----------
    name : str
        Experiment name (metadata ``experiment``, else the file stem) [-].
    field : ndarray
        Applied field H [A/m].
    magnetization : ndarray
        Magnetization M [A/m] (from ``M``, or ``B/mu0 - H``).
    time : ndarray or None
        Sample times [s], strictly increasing; None for quasi-static data.
    strain : ndarray or None
        Longitudinal strain [1].
    displacement : ndarray or None
        Tip displacement y [m].
    current : ndarray or None
        Solenoid current I [A].
    temperature : ndarray or None
        Temperature T [K].
    metadata : dict
        ``# key: value`` metadata lines, values as strings [-].
    source : str
        File the experiment was read from, or ``""`` [-].

    Examples
    --------
    >>> import numpy as np
    >>> from hystctl import Experiment
    >>> H = np.linspace(-1e5, 1e5, 5)  # [A/m]
    >>> ramp = Experiment("ramp", H, 4e5 * np.tanh(H / 3e4), metadata={"frequency_Hz": "1"})
    >>> len(ramp), ramp.frequency
    (5, 1.0)
    """

    name: str
    field: np.ndarray
    magnetization: np.ndarray
    time: np.ndarray | None = None
    strain: np.ndarray | None = None
    displacement: np.ndarray | None = None
    current: np.ndarray | None = None
    temperature: np.ndarray | None = None
    metadata: dict[str, str] = field(default_factory=dict)
    source: str = ""

    def __len__(self) -> int:
        return int(self.field.size)

    @property
    def material(self) -> str:
        """Material named in the metadata, or ``""`` [-]."""
        return self.metadata.get("material", "")

    @property
    def frequency(self) -> float | None:
        """Drive frequency from the metadata ``frequency_Hz`` [Hz], or None."""
        value = self.metadata.get("frequency_Hz")
        try:
            return None if value is None else float(value)
        except ValueError:
            return None

    def with_(self, **changes) -> Experiment:
        """A copy with some fields replaced."""
        return replace(self, **changes)
