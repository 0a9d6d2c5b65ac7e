"""The actuator's interlock limits and what a trip reports."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rths_msgs_py.models.plants import PlantError


@dataclass(frozen=True, kw_only=True)
class ActuatorLimits:
    """Interlock limits (the paper's actuator: +-10 in stroke, 110 kip capacity).

    The paper gives no velocity rating; the default 5 m/s lies above every test of the
    project's campaigns (the fastest identification test reaches 3 m/s on Model #2), so a lab
    sets its own actuator's figure.
    """

    stroke_m: float = 0.254
    force_n: float = 489e3
    velocity_m_s: float = 5.0

    def __post_init__(self) -> None:
        for name in ('stroke_m', 'force_n', 'velocity_m_s'):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                msg = f'limits.{name}: must be positive, got {value!r}'
                raise PlantError(msg)


COMMAND_VELOCITY_WINDOW_S = 0.01
"""The command's velocity is its change over this long (one step is its jump)."""


@dataclass(frozen=True, kw_only=True)
class CommandLimits:
    """The limits a lab's controller puts on the command, checked before the command is applied.

    A command beyond one trips the interlock at its step and is never applied: the actuator
    holds its last position. The jump is the change from the previous command (from rest for
    the first); the velocity is the change over :data:`COMMAND_VELOCITY_WINDOW_S`, so that a
    sustained run-away is caught as well as a single step. ``inf``: no limit (the actuator's
    own stroke and velocity limits still apply).
    """

    displacement_m: float = math.inf
    velocity_m_s: float = math.inf
    step_m: float = math.inf

    def __post_init__(self) -> None:
        for name in ('displacement_m', 'velocity_m_s', 'step_m'):
            value = getattr(self, name)
            if math.isnan(value) or value <= 0:
                msg = f'command_limits.{name}: must be positive, got {value!r}'
                raise PlantError(msg)

    @property
    def limited(self) -> bool:
        """Whether any limit is finite."""
        return not all(math.isinf(v) for v in (self.displacement_m, self.velocity_m_s, self.step_m))


@dataclass(frozen=True, kw_only=True)
class Trip:
    """An interlock trip: the step it happened at and why."""

    step: int
    reason: str
