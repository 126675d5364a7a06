"""Data generators independent of the homogenized energy model the diagnosis fits.

* :mod:`.jiles_atherton` -- Jiles-Atherton hysteresis with Bertotti's dynamic
  field, sensor effects, creep in holds and a two-phase (non-normal) pinning
  distribution, at material scales over several decades.
* :mod:`.multifrequency` -- soft-magnetic triangle-field loops at three drive
  frequencies between 100 and 200 Hz (JA + Bertotti dynamic loss, no dwell, no
  strain): the blind multi-frequency case of issue 10.
"""
