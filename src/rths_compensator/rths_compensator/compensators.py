"""Compensator types, their construction from a specification, and the running compensator.

A compensator is fully described at run time by its overall discrete transfer function
``num/den`` in powers of ``z^-1`` at the loop rate; every type (the FIR compensator of Eq. 6
and the baselines of Table 2) is built into that form and run by one
:class:`~rths_compensator.filters.StreamingFilter`.

Implemented types: ``none`` (the command is the desired displacement).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rths_compensator.filters import FloatArray, StreamingFilter

COMPENSATOR_TYPES: tuple[str, ...] = ('none',)


class CompensatorError(ValueError):
    """A compensator that cannot be built; the message says which field and why."""


@dataclass(frozen=True, kw_only=True)
class CompensatorSpec:
    """What the user asks for.

    Attributes:
        type: One of :data:`COMPENSATOR_TYPES`.

    """

    type: str = 'none'

    def __post_init__(self) -> None:
        if self.type not in COMPENSATOR_TYPES:
            msg = (
                f'compensator.type: unknown compensator type {self.type!r} '
                f'(choose from {", ".join(COMPENSATOR_TYPES)})'
            )
            raise CompensatorError(msg)


@dataclass(frozen=True, kw_only=True)
class CompensatorDesign:
    """A built compensator: its overall transfer function and a report of its design."""

    type: str
    rate_hz: float
    num: FloatArray = field(repr=False)
    den: FloatArray = field(repr=False)
    report: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """A JSON-friendly description for status topics and reports."""
        return {
            'type': self.type,
            'rate_hz': self.rate_hz,
            'num_len': int(self.num.size),
            'den_len': int(self.den.size),
            **self.report,
        }


def build_design(spec: CompensatorSpec, *, rate_hz: float) -> CompensatorDesign:
    """Build the compensator ``spec`` describes for the loop rate.

    Raises:
        CompensatorError: The design cannot be made.

    """
    if spec.type == 'none':
        return CompensatorDesign(
            type='none', rate_hz=rate_hz, num=np.array([1.0]), den=np.array([1.0])
        )
    msg = f'compensator.type: {spec.type!r} has no builder'  # pragma: no cover
    raise CompensatorError(msg)  # pragma: no cover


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
