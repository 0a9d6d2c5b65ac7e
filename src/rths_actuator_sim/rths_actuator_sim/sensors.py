"""The actuator's sensors: seeded noise, the converters, and the measurements they give."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rths_actuator_sim.limits import Trip
from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.models.plants import PlantError


@dataclass(frozen=True, kw_only=True)
class SensorNoise:
    """Gaussian sensor noise added to the published measurements (not to the plant's state)."""

    displacement_std_m: float = 0.0
    force_std_n: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ('displacement_std_m', 'force_std_n'):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                msg = f'noise.{name}: must be >= 0, got {value!r}'
                raise PlantError(msg)


@dataclass(frozen=True, kw_only=True)
class Converters:
    """The D/A on the command and the A/D on the measured displacement: quantised, saturated.

    The vRTHS benchmark's converters: 18-bit quantisation (a step of ``2^-18``) and saturation
    at +-3.8, applied to the signals in metres as its package does.
    """

    step: float = 2.0**-18
    saturation: float = 3.8

    def __post_init__(self) -> None:
        for name in ('step', 'saturation'):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                msg = f'converters.{name}: must be positive, got {value!r}'
                raise PlantError(msg)

    def convert(self, value: FloatArray | float) -> FloatArray | float:
        """The converted value (or values): saturated, then rounded to the nearest step.

        Rounding is to the nearest step, half to even: Python's ``round`` on one value (a loop
        step's, with Python's arithmetic), ``numpy.rint`` on an array, which round alike.
        """
        if isinstance(value, float):
            return round(min(max(value, -self.saturation), self.saturation) / self.step) * self.step
        held = np.minimum(np.maximum(value, -self.saturation), self.saturation)
        return np.rint(held / self.step) * self.step


@dataclass(frozen=True, kw_only=True)
class Measurement:
    """One step's measurement: displacement (m), velocity (m/s), restoring force (N)."""

    displacement: float
    velocity: float
    force: float


@dataclass(frozen=True, kw_only=True)
class MeasurementSeries:
    """Measurements of a whole run as arrays (up to a trip, if one happened)."""

    displacement: FloatArray
    velocity: FloatArray
    force: FloatArray
    trip: Trip | None = None
