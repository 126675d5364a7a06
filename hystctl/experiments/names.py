"""The names commands take, importable without the numerics (every ``--help`` reads them)."""

#: The studies of ``hystctl study`` (:mod:`hystctl.experiments.study`).
STUDIES = ("milling-50hz", "mismatch", "delta-h", "bias", "stroke", "scale-factor",
           "discrepancy", "round-trip", "robust")
