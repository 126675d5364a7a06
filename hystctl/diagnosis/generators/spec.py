"""What a foreign-family generator makes: the spec the Jiles-Atherton and Bouc-Wen
generators share (the fields mirror :class:`~hystctl.diagnosis.synthetic.SyntheticSpec`;
each family sets its own material ranges and label)."""

from __future__ import annotations

from dataclasses import dataclass

from hystctl.diagnosis.catalogue import CAUSES, NONE, is_compound
from hystctl.diagnosis.generators.conditions import LabConditions

#: What a generator can hide: nothing, or one catalogued cause [-].
EFFECTS = (NONE,) + CAUSES


@dataclass(frozen=True)
class ForeignSpec:
    """What to generate.

    Attributes
    ----------
    effect : str
        ``"none"``, a catalogue cause or several joined as
        :func:`~hystctl.diagnosis.catalogue.combine` joins them (``"a+b"``) [-].
    seed : int
        Random seed (material, strength, noise) [-].
    noise : str
        ``"white"`` or ``"ar1"`` [-].
    noise_level : float
        Noise standard deviation as a fraction of each channel's range [1].
    ar_coefficient : float
        Lag-1 coefficient of AR(1) noise [1].
    effect_min, effect_max : float
        Range of the effect's RMS size in noise standard deviations [1].
    coercive_range : tuple of float
        Range of the family's coercive (pinning) field, drawn log-uniformly [A/m].
    saturation_range : tuple of float
        Range of M_s, drawn log-uniformly [A/m].
    samples_per_cycle : int
        Samples per drive period [-].
    material : str
        Material label written into every file's header [-].
    conditions : LabConditions
        Field-channel noise, quantization and drift of the record
        (:mod:`hystctl.diagnosis.generators.conditions`) [-].
    """

    effect: str = NONE
    seed: int = 0
    noise: str = "white"
    noise_level: float = 0.003
    ar_coefficient: float = 0.8
    effect_min: float = 1.5
    effect_max: float = 3.0
    coercive_range: tuple[float, float] = (10.0, 1.0e4)
    saturation_range: tuple[float, float] = (3.0e4, 3.0e6)
    samples_per_cycle: int = 600
    material: str = "synthetic"
    conditions: LabConditions = LabConditions()

    def __post_init__(self) -> None:
        name = type(self).__name__
        if self.effect not in EFFECTS and not is_compound(self.effect):
            raise ValueError(f"{name}.effect = {self.effect!r}; use one of {', '.join(EFFECTS)}")
        if self.noise not in ("white", "ar1"):
            raise ValueError(f"{name}.noise = {self.noise!r}; use white or ar1")
        if not 0 <= self.noise_level < 0.2 or not 0 <= self.ar_coefficient < 1:
            raise ValueError(f"{name}: need 0 <= noise_level < 0.2 and 0 <= ar_coefficient < 1")
        if not 0 < self.effect_min <= self.effect_max:
            raise ValueError(f"{name}: need 0 < effect_min <= effect_max")
        for lo, hi in (self.coercive_range, self.saturation_range):
            if not 0 < lo <= hi:
                raise ValueError(f"{name}: ranges need 0 < low <= high")
