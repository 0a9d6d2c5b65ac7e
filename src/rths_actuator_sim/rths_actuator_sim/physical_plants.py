"""Physical plants whose states hold the specimen (the vRTHS transfer system's form).

A :class:`PhysicalPlant` is re-discretised for each stiffness a specimen's schedule takes, and
with a Bouc-Wen specimen (:mod:`rths_msgs_py.models.specimen`) it is discretised over a
sub-step with the hysteretic force as a second input (:class:`HystereticPlant`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.models.plants import DiscretePlant

__all__ = ['HystereticPlant', 'PhysicalPlant']


@dataclass(frozen=True, kw_only=True)
class HystereticPlant:
    """A physical plant over one sub-step with a second input, the specimen's hysteretic force.

    ``x+ = phi x + g_u v + g_f f_h`` (both inputs held over the sub-step, exact ZOH); the outputs
    ``[x, x', x'', F] = c x + d_f f_h`` at any instant.

    Attributes:
        substeps: Sub-steps per loop step.
        phi: ``e^{A h}`` with ``h = dt / substeps``.
        g_u: Command input over the sub-step.
        g_f: Hysteretic-force input over the sub-step.
        c: Continuous output matrix ``(4, n)``.
        d_f: The hysteretic force's direct term on the outputs ``(4,)``.
        displacement_state: Index of the specimen's displacement in the state.

    """

    substeps: int
    phi: FloatArray = field(repr=False)
    g_u: FloatArray = field(repr=False)
    g_f: FloatArray = field(repr=False)
    c: FloatArray = field(repr=False)
    d_f: FloatArray = field(repr=False)
    displacement_state: int = 3


class PhysicalPlant(Protocol):
    """A physical model whose specimen is part of the states (the vRTHS transfer system)."""

    @property
    def stiffness_n_per_m(self) -> float:
        """The specimen's stiffness in the model."""
        ...

    def with_stiffness(self, stiffness_n_per_m: float) -> PhysicalPlant:
        """The same model with another specimen stiffness (damping and mass unchanged)."""
        ...

    def discretise(self, *, rate_hz: float) -> DiscretePlant:
        """Exact ZOH at the loop rate."""
        ...

    def discretise_stiffnesses(
        self, stiffnesses: Sequence[float], *, rate_hz: float
    ) -> list[DiscretePlant]:
        """:meth:`discretise` with each of these specimen stiffnesses (batched)."""
        ...

    def discretise_hysteretic(self, *, rate_hz: float, substeps: int) -> HystereticPlant:
        """Exact ZOH over a sub-step, with the hysteretic force as a second input."""
        ...
