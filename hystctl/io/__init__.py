"""Edges: configuration files, measured-data files and HDF5 results."""
