"""Robust control (Section 3).

Weights (Section 3.2), the generalized plant (22)-(24), the assumptions of
Section 3.1.1, H2 / H-infinity synthesis (Theorems 1 and 2) and analysis.
"""
