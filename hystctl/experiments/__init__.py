"""Orchestration: one run of one experiment.

Each function takes config dataclasses and loaded data, calls the numerics and
returns a result dataclass.  It does no file I/O and never imports the edges
(typer, h5py, yaml, matplotlib); the CLI loads, calls and writes.
"""
