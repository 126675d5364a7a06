"""One home per result schema: ``hystctl/results/<command>.py``.

An edge above the orchestration (it reads and writes :mod:`hystctl.experiments`'
result types) built on the file edges of :mod:`hystctl.io`; it was ``hystctl.io.results``.

Each module owns one HDF5 tree: ``tree(...)`` builds it from the experiment's
result, ``write(path, ...)`` writes it atomically with the config and provenance
(:func:`hystctl.io.hdf5.write_result`), and ``read(path)`` reads it back, refusing
(one line, exit 2) a file another command wrote.  The CLI and the report go through
these and nothing else.

* :mod:`~hystctl.results.fit`, :mod:`~hystctl.results.invert`,
  :mod:`~hystctl.results.synth`, :mod:`~hystctl.results.simulate`,
  :mod:`~hystctl.results.study`, :mod:`~hystctl.results.diagnose`,
  :mod:`~hystctl.results.sweep`: the commands' results;
* :mod:`~hystctl.results.table`: the row table study and sweep share;
  :mod:`hystctl.io.controller`: the ``controller`` group synth, simulate and study share.
"""
