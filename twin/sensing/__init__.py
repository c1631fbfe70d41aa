"""Sensing: the photogrammetry sensor, the Kalman filters and the observer (the loop's one call).

Layer 3 of the twin, beside the plant (design.md §6, §7, §13): it reads the plant only through
``PlantView`` and imports no simulator.
"""

from twin.sensing.estimation import EstimatorConfig, OrientationChart, PoseFilter, StageFilter
from twin.sensing.observer import EncoderConfig, Observation, Observer, SensingConfig
from twin.sensing.plant_view import PlantView, RayHitsView
from twin.sensing.sensor import (
    OBJECTS,
    Measurement,
    ObjectMeasurement,
    PhotogrammetrySensor,
    SensorConfig,
    kabsch,
)

__all__ = [
    "EstimatorConfig",
    "OrientationChart",
    "PoseFilter",
    "StageFilter",
    "EncoderConfig",
    "Observation",
    "Observer",
    "SensingConfig",
    "PlantView",
    "RayHitsView",
    "OBJECTS",
    "Measurement",
    "ObjectMeasurement",
    "PhotogrammetrySensor",
    "SensorConfig",
    "kabsch",
]
