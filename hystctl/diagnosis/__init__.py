"""Model-discrepancy diagnosis: catalogue of causes, fingerprints, selection, synthetic sets.

* :mod:`.catalogue` -- the causes, the data each needs, fingerprints, extensions;
* :mod:`.statistics` -- effective sample size, n_eff-corrected regressions, BIC;
* :mod:`.engine` -- :func:`~.engine.diagnose`: base fit, held-out test, selection;
* :mod:`.synthetic` -- data sets with one hidden effect, for tests and ``make all``.
"""
