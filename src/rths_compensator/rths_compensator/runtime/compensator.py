"""A running compensator: a design and the filter state that applies it."""

from __future__ import annotations

from rths_compensator.design.compensator_design import CompensatorDesign, CompensatorError
from rths_compensator.runtime.filters import StreamingFilter
from rths_msgs_py.arrays import FloatArray


class Compensator:
    """A running compensator: a design and the filter state that applies it.

    A feedback design (:attr:`CompensatorDesign.has_feedback`) takes the measurement as well:
    ``u = G_C(G(desired) - measured)``.
    """

    def __init__(self, design: CompensatorDesign) -> None:
        self.design = design
        self._filter = StreamingFilter(design.num, design.den)
        self._feedback = (
            StreamingFilter(design.feedback_num, design.feedback_den)
            if design.has_feedback
            else None
        )

    @property
    def uses_measurement(self) -> bool:
        """Whether :meth:`step` needs the measurement."""
        return self._feedback is not None

    def step(self, desired: float, measured: float = 0.0) -> float:
        """Return the command for this step's desired displacement (and last measurement)."""
        shaped = self._filter.step(desired)
        if self._feedback is None:
            return shaped
        return self._feedback.step(shaped - measured)

    def filter(self, desired: FloatArray) -> FloatArray:
        """Commands for a whole desired history (continuing the current state).

        Raises:
            CompensatorError: A feedback design (its commands depend on the measurements).

        """
        if self._feedback is not None:
            msg = f'{self.design.type}: a feedback compensator has no open-loop command history'
            raise CompensatorError(msg)
        return self._filter.filter(desired)

    def reset(self) -> None:
        """Return to rest."""
        self._filter.reset()
        if self._feedback is not None:
            self._feedback.reset()

    def prime(self, history: FloatArray) -> None:
        """Take the state it would have after running on ``history`` (a bumpless start)."""
        self._filter.prime(history)
