"""Hysteresis models (Section 2.1 of the paper).

* :mod:`.parameters` -- frozen parameter dataclasses and the named Terfenol-D set;
* :mod:`.densities` -- coercive and interaction field densities (9)-(11) and the
  composite Gauss-Legendre quadrature of (14);
* :mod:`.base` -- the small model interface every model and extension implements;
* :mod:`.hem` -- the homogenized energy model (12)-(14) with the relay kernel (8);
* :mod:`.extensions`, :mod:`.thermal`, :mod:`.nonparametric` -- the effects diagnosis
  adds to it;
* :mod:`.jiles_atherton` -- the Jiles-Atherton model with Bertotti dynamics, a second
  hysteresis family (the diagnosis's independent data generator runs it).
"""
