"""A running compensator: a design and the filter state that applies it."""

from __future__ import annotations

from rths_compensator.design.compensator_design import CompensatorDesign
from rths_compensator.runtime.filters import StreamingFilter
from rths_msgs_py.arrays import FloatArray


class Compensator:
    """A running compensator: a design and the filter state that applies it."""

    def __init__(self, design: CompensatorDesign) -> None:
        self.design = design
        self._filter = StreamingFilter(design.num, design.den)

    def step(self, desired: float) -> float:
        """Return the command for this step's desired displacement."""
        return self._filter.step(desired)

    def filter(self, desired: FloatArray) -> FloatArray:
        """Commands for a whole desired history (continuing the current state)."""
        return self._filter.filter(desired)

    def reset(self) -> None:
        """Return to rest."""
        self._filter.reset()

    def prime(self, history: FloatArray) -> None:
        """Take the state it would have after running on ``history`` (a bumpless start)."""
        self._filter.prime(history)
