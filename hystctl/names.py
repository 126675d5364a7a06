"""The names every layer shares, each defined once, and the one check of each.

Controller kinds, controller structures, the paper's disturbance cases and the W_d
designs they use, and the diagnosis sweep's data generators.  Standard library only,
so that the CLI can read them without importing the numerics; every other module
imports them from here (``hystctl.control.controller.KINDS`` and the like are these
objects).
"""

from __future__ import annotations

from hystctl.errors import ConfigError, SimulationError, SynthesisError

#: Controller kinds: H2 and H-infinity synthesis (Section 3.3).
KINDS = ("h2", "hinf")

#: Controller structures: ``1dof`` (K sees only e = r - y, the paper's),
#: ``feedforward`` (the same feedback plus the model-based feedforward of the known
#: reference, :mod:`hystctl.control.feedforward`) and ``2dof`` (a synthesized
#: two-input K: u = K_r r + K_y y_measured, :mod:`hystctl.control.twodof`).
STRUCTURES = ("1dof", "feedforward", "2dof")

#: The paper's disturbance cases (Section 4): i (v = u), ii (the inverse in the loop),
#: iii (a linear scale factor).
CASES = ("case-i", "case-ii", "case-iii")

#: The W_d designs a controller is synthesized for (Section 3.2: W_d ii and W_d iii).
DESIGNS = ("ii", "iii")

#: The design each case runs with: case i uses the case ii design.
DESIGN_FOR_CASE = {"case-i": "ii", "case-ii": "ii", "case-iii": "iii"}

#: Data generators of the diagnosis: ``hem``, the homogenized energy model diagnose
#: fits; ``ja``, Jiles-Atherton; ``bw``, Bouc-Wen.
GENERATORS = ("hem", "ja", "bw")

#: What ``--generator both`` names (and the sweep runs by default), as before ``bw``.
BOTH_GENERATORS = ("hem", "ja")


def check_kind(kind: str, error: type[Exception] = SynthesisError) -> str:
    """``kind`` if it is one of :data:`KINDS`, else ``error`` in one line naming them
    (each entry point passes its own error class: the CLI's exit code follows it)."""
    if kind not in KINDS:
        raise error(f"unknown controller kind {kind!r}; use --controller {' or '.join(KINDS)}")
    return kind


def check_case(case: str, error: type[Exception] = SimulationError) -> str:
    """``case`` if it is one of :data:`CASES`, else ``error`` naming them."""
    if case not in CASES:
        raise error(f"unknown case {case!r}; use one of {', '.join(CASES)}")
    return case


def check_generator(generator: str, error: type[Exception] = ConfigError) -> str:
    """``generator`` if it is one of :data:`GENERATORS`, else ``error`` naming them."""
    if generator not in GENERATORS:
        raise error(f"--generator {generator!r}: use {', '.join(GENERATORS[:-1])} or "
                    f"{GENERATORS[-1]}")
    return generator
