"""Robust control (Section 3): weights, the generalized plant (22)-(24), H2 and H-infinity synthesis."""
