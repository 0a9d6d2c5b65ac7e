"""A running compensator: a design and the filter state that applies it."""

from __future__ import annotations

from rths_compensator.design.compensator_design import (
    AdaptiveLaw,
    CompensatorDesign,
    CompensatorError,
)
from rths_compensator.runtime.filters import StreamingFilter
from rths_msgs_py.arrays import FloatArray


class Compensator:
    """A running compensator: a design and the filter state that applies it.

    A feedback design (:attr:`CompensatorDesign.has_feedback`) takes the measurement as well:
    ``u = G_C(G(desired) - measured)``. An adaptive design
    (:attr:`CompensatorDesign.adaptive`) runs its law instead of ``num/den``: the law adapts
    its coefficients from the measurement and makes the command from the desired displacement.
    In every case ``measured`` is the last measurement, that of the previous step's command;
    the in-process loop and the node pass the same one, so both give the same commands.
    """

    def __init__(self, design: CompensatorDesign) -> None:
        self.design = design
        self._filter = StreamingFilter(design.num, design.den)
        self._feedback = (
            StreamingFilter(design.feedback_num, design.feedback_den)
            if design.has_feedback
            else None
        )
        self._law: AdaptiveLaw | None = (
            design.adaptation.start(design.rate_hz) if design.adaptation is not None else None
        )

    @property
    def uses_measurement(self) -> bool:
        """Whether :meth:`step` needs the measurement (a feedback or an adaptive design)."""
        return self._feedback is not None or self._law is not None

    @property
    def law(self) -> AdaptiveLaw | None:
        """The adaptive law of an adaptive design (its coefficients), else ``None``."""
        return self._law

    def step(self, desired: float, measured: float = 0.0) -> float:
        """Return the command for this step's desired displacement (and last measurement)."""
        if self._law is not None:
            return self._law.step(desired, measured)
        shaped = self._filter.step(desired)
        if self._feedback is None:
            return shaped
        return self._feedback.step(shaped - measured)

    def filter(self, desired: FloatArray) -> FloatArray:
        """Commands for a whole desired history (continuing the current state).

        Raises:
            CompensatorError: A feedback or adaptive design (its commands depend on the
                measurements).

        """
        if self._feedback is not None or self._law is not None:
            kind = 'a feedback' if self._feedback is not None else 'an adaptive'
            msg = f'{self.design.type}: {kind} compensator has no open-loop command history'
            raise CompensatorError(msg)
        return self._filter.filter(desired)

    def reset(self) -> None:
        """Return to rest."""
        self._filter.reset()
        if self._law is not None:
            self._law.reset()
        if self._feedback is not None:
            self._feedback.reset()

    def advance(self, inputs: FloatArray) -> None:
        """Continue the shaping filter's state over ``inputs``, outputs dropped.

        A warm start (:meth:`prime`) brought up to date with the inputs that came since. Not
        for an adaptive law: prime that again.
        """
        if self._law is not None:
            msg = f'{self.design.type}: an adaptive law is primed again, not advanced'
            raise CompensatorError(msg)
        self._filter.filter(inputs)

    def prime(self, history: FloatArray) -> None:
        """Take the state it would have after running on ``history`` (a bumpless start)."""
        self._filter.prime(history)
        if self._law is not None:
            self._law.prime(history)
