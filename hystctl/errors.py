"""Exception types.  Every user-facing failure is a :class:`HystctlError`.

The CLI turns a ``HystctlError`` into one line on stderr and exit code 2.  The
message must say *what* is wrong, *where* (file, line, key) and *how to fix it*.
They subclass built-in exceptions so that library users can catch them as
usual (``ConfigError`` is a ``ValueError``).
"""

from __future__ import annotations


class HystctlError(Exception):
    """Base class of all errors hystctl reports to a user."""


class ConfigError(HystctlError, ValueError):
    """A configuration file or parameter set is malformed or unphysical."""


class DataFormatError(HystctlError, ValueError):
    """A measured-data file breaks the format of ``docs/data-format.md``."""


class FitError(HystctlError, RuntimeError):
    """A least-squares fit failed or did not converge."""


class SynthesisError(HystctlError, RuntimeError):
    """A controller synthesis problem is infeasible or violates an assumption."""


class SimulationError(HystctlError, RuntimeError):
    """A simulation could not be set up or run."""


class DiagnosisError(HystctlError, ValueError):
    """A data set cannot be diagnosed as given."""
