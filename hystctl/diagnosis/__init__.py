"""Model discrepancy: residual fingerprints, a catalogue of physical effects, held-out selection."""
