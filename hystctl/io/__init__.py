"""File edges: configuration files, measured-data files, HDF5 primitives, limits.

They read and write files for every layer and import no layer above the numerics
(not :mod:`hystctl.experiments`, :mod:`hystctl.runs` or :mod:`hystctl.results`;
``tests/test_layers.py``).  The result file of each command, which reads and writes
the experiments' result types, is in :mod:`hystctl.results`.
"""
