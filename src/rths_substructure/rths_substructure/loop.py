"""The whole loop in one process: the same cores the nodes run, without DDS in between.

A lock-step run through the node graph and :func:`run_tracking` give the same numbers, because
each step performs the same arithmetic in the same order: the compensator turns the desired
displacement into the command, the actuator holds the command for one interval and measures.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rths_actuator_sim.core import ActuatorSimulator, Trip
from rths_compensator.compensators import Compensator

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, kw_only=True)
class LoopRecord:
    """Every step's signals of a tracking run (SI units)."""

    rate_hz: float
    desired: FloatArray
    command: FloatArray
    displacement: FloatArray
    velocity: FloatArray
    force: FloatArray
    trip: Trip | None = None

    @property
    def steps(self) -> int:
        """Steps run."""
        return int(self.desired.size)


def run_tracking(
    desired: npt.ArrayLike,
    *,
    compensator: Compensator,
    actuator: ActuatorSimulator,
    rate_hz: float,
) -> LoopRecord:
    """Run an actuator-tracking test step by step in this process, up to an interlock trip.

    A trip at step k ends the run as in the node graph: steps ``0..k-1`` are kept.
    """
    d = np.asarray(desired, dtype=float).reshape(-1)
    out = np.empty((4, d.size))
    trip = None
    steps = d.size
    for k, x_d in enumerate(d):
        u = compensator.step(float(x_d))
        m = actuator.step(u)
        if isinstance(m, Trip):
            trip, steps = m, k
            break
        out[:, k] = (u, m.displacement, m.velocity, m.force)
    return LoopRecord(
        rate_hz=rate_hz,
        desired=d[:steps],
        command=out[0, :steps],
        displacement=out[1, :steps],
        velocity=out[2, :steps],
        force=out[3, :steps],
        trip=trip,
    )
