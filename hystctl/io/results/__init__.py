"""One home per result schema: ``hystctl/io/results/<command>.py``.

Each module owns one HDF5 tree: ``tree(...)`` builds it from the experiment's
result, ``write(path, ...)`` writes it atomically with the config and provenance
(:func:`hystctl.io.hdf5.write_result`), and ``read(path)`` reads it back, refusing
(one line, exit 2) a file another command wrote.  The CLI and the report go through
these and nothing else.

* :mod:`~hystctl.io.results.fit`, :mod:`~hystctl.io.results.invert`,
  :mod:`~hystctl.io.results.synth`, :mod:`~hystctl.io.results.simulate`,
  :mod:`~hystctl.io.results.study`, :mod:`~hystctl.io.results.diagnose`,
  :mod:`~hystctl.io.results.sweep`: the commands' results;
* :mod:`~hystctl.io.results.table`: the row table study and sweep share;
  :mod:`hystctl.io.controller`: the ``controller`` group synth, simulate and study share.
"""
