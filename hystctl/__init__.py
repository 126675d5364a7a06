"""hystctl: batch experiment runner for hysteretic smart-material actuators.

The method follows R.C. Smith and J. Nealis, "Model-based robust control design
for magnetostrictive transducers operating in hysteretic and nonlinear regimes"
(the paper in ``shared/paper/``).  Layers:

* pure numerics: :mod:`hystctl.models`, :mod:`hystctl.inverse`,
  :mod:`hystctl.fitting`, :mod:`hystctl.transducer`, :mod:`hystctl.control`,
  :mod:`hystctl.simulation`, :mod:`hystctl.diagnosis`;
* orchestration (one run of one experiment): :mod:`hystctl.experiments`;
* edges: :mod:`hystctl.io` (config, data files, HDF5), :mod:`hystctl.figures`,
  :mod:`hystctl.cli`.
"""

__version__ = "0.1.0"
