"""The plant: the true cell simulated in pybullet, and the descriptions it loads.

Layer 3 of the twin (design.md §5, §13): the only package that imports pybullet and the only code
that holds the true cell besides the metrics. Sensing reads it through ``twin.sensing.PlantView``.
"""

from twin.plant.plant import (
    Contact,
    LimitFlags,
    PartPoses,
    Plant,
    PlantConfig,
    RayHits,
    TruthFrames,
)

__all__ = ["Contact", "LimitFlags", "PartPoses", "Plant", "PlantConfig", "RayHits", "TruthFrames"]
