"""Switching a multi-actuator compensator while a test runs, without a bump in any command.

The multi-actuator counterpart of :class:`~rths_compensator.runtime.switching.SwitchingCompensator`:
a :class:`ChannelSwitchingCompensator` applies the active MIMO FIR (or passes the targets
through) one target vector a step and keeps the recent targets. A requested design takes
effect at the next step:

1. Warm start: an FIR's state is its last ``n`` inputs, so the new filter is given the targets
   it would have seen had it been running (exact when the history holds them: up to
   ``history_steps`` taps).
2. Blend: the difference between the two filters' commands at the switching step is added to
   the new filter's and faded out over ``blend_steps`` (the same raised cosine as one
   channel's), so every command is continuous at the switch and is the new filter's after.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from rths_compensator.design.mimo_fir import MimoFirDesign, MimoFirFilter
from rths_compensator.runtime.switching import SwitchEvent, blend_weight
from rths_msgs_py.arrays import FloatArray

__all__ = ['ChannelDesign', 'ChannelSwitchingCompensator']


@dataclass(frozen=True, kw_only=True)
class ChannelDesign:
    """A multi-actuator compensator to run: a MIMO FIR, or none (the commands are the targets).

    Attributes:
        mimo: The MIMO FIR (``None``: no compensation).
        summary: How the design is announced on ``/rths/compensator/state`` (its type first).

    """

    mimo: MimoFirDesign | None
    summary: dict[str, Any] = field(default_factory=dict)

    def same_filter(self, other: ChannelDesign) -> bool:
        """Whether the two run the same filter (no compensation both, or the same taps)."""
        if self.mimo is None or other.mimo is None:
            return self.mimo is other.mimo
        return bool(np.array_equal(self.mimo.taps, other.mimo.taps))


class _PassThrough:
    """No compensation: each command is its target."""

    def step(self, targets: FloatArray) -> FloatArray:
        return targets


def _running(design: ChannelDesign, recent: FloatArray) -> MimoFirFilter | _PassThrough:
    """The filter of ``design``, its state that of having run over ``recent`` (oldest first)."""
    if design.mimo is None:
        return _PassThrough()
    running = MimoFirFilter(design.mimo)
    running.prime(recent)
    return running


class ChannelSwitchingCompensator:
    """The active multi-actuator compensator, switchable at a step boundary without a bump.

    Args:
        design: The first design.
        channels: The number of actuators.
        history_steps: Target vectors kept for the warm start.
        blend_steps: Steps over which the switching offset fades out (0: no blend).

    """

    def __init__(
        self,
        design: ChannelDesign,
        *,
        channels: int,
        history_steps: int = 4096,
        blend_steps: int = 102,
    ) -> None:
        self.design = design
        self.blend_steps = max(0, blend_steps)
        self._history = np.zeros((2 * max(1, history_steps), channels))  # each row twice
        self._size = max(1, history_steps)
        self._newest = 0
        self._filled = 0
        self._filter = _running(design, self._history[:0])
        self._pending: ChannelDesign | None = None
        self._lock = threading.Lock()  # requests come from another thread than the steps
        self._offset = np.zeros(channels)
        self._blend_left = 0
        self.step_index = 0

    def request(self, design: ChannelDesign) -> bool:
        """Switch to ``design`` at the next step (a later request replaces an earlier one).

        Returns:
            Whether a switch is pending now (``False``: ``design`` runs the filter already
            running, and a pending switch is dropped).

        """
        with self._lock:
            if design.same_filter(self.design):
                self._pending = None
                return False
            self._pending = design
            return True

    @property
    def switching_pending(self) -> bool:
        """Whether a switch waits for the next step."""
        return self._pending is not None

    def _recent(self) -> FloatArray:
        """The targets kept, oldest first."""
        n = min(self._filled, self._size)
        start = (self._newest - n) % self._size
        return self._history[start : start + n]

    def step(self, targets: npt.ArrayLike) -> tuple[FloatArray, SwitchEvent | None]:
        """The commands for this step's targets, and the switch made at it."""
        x = np.asarray(targets, dtype=float)
        y = self._filter.step(x)
        event = None
        if self._pending is not None:
            with self._lock:
                prepared, self._pending = self._pending, None
            if prepared is not None:
                y, event = self._switch(prepared, x, y)
        if self._blend_left > 0:
            y = y + self._offset * blend_weight(
                self.blend_steps - self._blend_left, self.blend_steps
            )
            self._blend_left -= 1
        self._history[self._newest] = self._history[self._newest + self._size] = x
        self._newest = (self._newest + 1) % self._size
        self._filled += 1
        self.step_index += 1
        return y, event

    def _switch(
        self, design: ChannelDesign, x: FloatArray, old_output: FloatArray
    ) -> tuple[FloatArray, SwitchEvent]:
        self._filter = _running(design, self._recent())
        new_output = self._filter.step(x)
        offset = old_output - new_output
        event = SwitchEvent(
            step=self.step_index,
            old=self.design.summary,
            new=design.summary,
            offset=float(np.max(np.abs(offset))),
        )
        self.design = design
        self._offset = offset
        self._blend_left = self.blend_steps
        return new_output, event
