"""Switching a multi-actuator compensator while a test runs, without a bump in any command.

The multi-actuator counterpart of :class:`~rths_compensator.runtime.switching.SwitchingCompensator`:
a :class:`ChannelSwitchingCompensator` applies the active MIMO FIR, or a SISO design per
actuator (:class:`Decentralised`), or passes the targets through, one target vector a step, and
keeps the recent targets. A requested design takes effect at the next step:

1. Warm start: the new filter is given the targets it would have seen had it been running (an
   FIR's state is its last ``n`` inputs: exact when the history holds them; a SISO design is
   primed on its actuator's targets as one channel's switch primes it).
2. Blend: the difference between the two filters' commands at the switching step is added to
   the new filter's and faded out over ``blend_steps`` (the same raised cosine as one
   channel's), so every command is continuous at the switch and is the new filter's after.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from rths_compensator.design.compensator_design import CompensatorDesign, peak_gain
from rths_compensator.design.decentralised import check_decentralised
from rths_compensator.design.mimo_fir import MimoFirDesign, MimoFirFilter
from rths_compensator.runtime.compensator import Compensator
from rths_compensator.runtime.switching import SwitchEvent, blend_weight
from rths_msgs_py.arrays import FloatArray

__all__ = [
    'AdaptiveChannels',
    'ChannelDesign',
    'ChannelFilter',
    'ChannelSwitchingCompensator',
    'Decentralised',
    'running_filter',
]


class ChannelFilter(Protocol):
    """A running multi-actuator compensator: warm-started on recent targets, stepped."""

    def prime(self, recent: npt.ArrayLike) -> None:
        """Take the state of having run over ``recent`` targets ``(steps, actuators)``."""

    def step(self, target: npt.ArrayLike, measured: npt.ArrayLike | None = None) -> FloatArray:
        """The commands for this step's targets (and the strokes measured at its start)."""
        ...


class AdaptiveChannels(Protocol):
    """An adaptive multi-actuator design (RoDeAC's loops): it adapts on the measured strokes."""

    def running(self) -> ChannelFilter:
        """Its loops at their start."""
        ...

    def peak_gain(self) -> float:
        """The largest gain of its start filters, from 0 to Nyquist."""
        ...


@dataclass(frozen=True, kw_only=True)
class ChannelDesign:
    """A multi-actuator compensator to run: a MIMO FIR, a SISO design per actuator, or none.

    Attributes:
        mimo: The MIMO FIR.
        siso: One SISO design per actuator, each on its own target (decentralised).
        summary: How the design is announced on ``/rths/compensator/state`` (its type first).

    Neither ``mimo`` nor ``siso``: no compensation, the commands are the targets.

    """

    mimo: MimoFirDesign | None = None
    siso: tuple[CompensatorDesign, ...] = ()
    adaptive: AdaptiveChannels | None = None
    summary: dict[str, Any] = field(default_factory=dict)

    @property
    def needs_measurement(self) -> bool:
        """Whether its running compensator takes the strokes measured.

        An adaptive one does, and a decentralised one with a SISO design that does (a
        feedback filter, an adaptive law, the adaptive FIR's re-identification).
        """
        return self.adaptive is not None or any(d.needs_measurement for d in self.siso)

    def same_filter(self, other: ChannelDesign) -> bool:
        """Whether the two run the same filter (the same taps, the same SISO filters, none).

        A design that uses the measured strokes (an adaptive one, a decentralised feedback or
        adaptive type) is the same only as itself: given again, its loops start again.
        """
        if self.adaptive is not None or other.adaptive is not None:
            return self.adaptive is other.adaptive
        if self.needs_measurement or other.needs_measurement:
            return self is other
        if (self.mimo is None) != (other.mimo is None) or len(self.siso) != len(other.siso):
            return False
        if self.mimo is not None and other.mimo is not None:
            return bool(np.array_equal(self.mimo.taps, other.mimo.taps))
        return all(
            a.type == b.type and np.array_equal(a.num, b.num) and np.array_equal(a.den, b.den)
            for a, b in zip(self.siso, other.siso, strict=True)
        )

    def peak_gain(self) -> float:
        """The largest gain from targets to commands, from 0 to Nyquist.

        A MIMO FIR's largest singular value, the largest of the SISO designs' ``|G|``; 1
        without compensation.
        """
        if self.adaptive is not None:
            return self.adaptive.peak_gain()
        if self.mimo is not None:
            return self.mimo.peak_gain()[0]
        return max((peak_gain(design)[0] for design in self.siso), default=1.0)


class Decentralised:
    """One SISO compensator per actuator, each on its own target (and its measured stroke)."""

    def __init__(self, designs: Sequence[CompensatorDesign]) -> None:
        check_decentralised(designs)
        self._channels = [Compensator(design) for design in designs]

    def prime(self, recent: npt.ArrayLike) -> None:
        """Take the state of having run over ``recent`` targets ``(steps, actuators)``."""
        r = np.asarray(recent, dtype=float).reshape(-1, len(self._channels))
        for j, channel in enumerate(self._channels):
            channel.prime(np.ascontiguousarray(r[:, j]))

    def step(self, target: npt.ArrayLike, measured: npt.ArrayLike | None = None) -> FloatArray:
        """The commands: each channel's compensator on its target (and its stroke)."""
        t = np.asarray(target, dtype=float)
        m = np.zeros(t.size) if measured is None else np.asarray(measured, dtype=float)
        return np.array(
            [
                channel.step(float(x), float(y))
                for channel, x, y in zip(self._channels, t, m, strict=True)
            ]
        )


class _PassThrough:
    """No compensation: each command is its target."""

    def prime(self, recent: npt.ArrayLike) -> None:
        """Nothing to warm: it has no state."""
        del recent

    def step(self, target: npt.ArrayLike, measured: npt.ArrayLike | None = None) -> FloatArray:
        """The targets themselves."""
        del measured
        return np.asarray(target, dtype=float)


def running_filter(design: ChannelDesign) -> ChannelFilter:
    """The running compensator of ``design`` at rest, on targets and strokes in m.

    The one the compensator node runs; a trial in one process steps the same, on the same
    numbers, so that the two give the same commands.
    """
    if design.adaptive is not None:
        return design.adaptive.running()
    if design.mimo is not None:
        return MimoFirFilter(design.mimo)
    if design.siso:
        return Decentralised(design.siso)
    return _PassThrough()


def _running(design: ChannelDesign, recent: FloatArray) -> ChannelFilter:
    """The filter of ``design``, its state that of having run over ``recent`` (oldest first)."""
    running = running_filter(design)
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
        self._measured: FloatArray | None = None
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

    @property
    def uses_measurement(self) -> bool:
        """Whether the next step needs the strokes measured (the active or pending design's)."""
        pending = self._pending  # one reference read: no lock needed
        return self.design.needs_measurement or (pending is not None and pending.needs_measurement)

    def step(
        self, targets: npt.ArrayLike, measured: npt.ArrayLike | None = None
    ) -> tuple[FloatArray, SwitchEvent | None]:
        """The commands for this step's targets, and the switch made at it.

        ``measured``: the strokes measured at the step's start (an adaptive design adapts on
        them; the others leave them).
        """
        x = np.asarray(targets, dtype=float)
        self._measured = None if measured is None else np.asarray(measured, dtype=float)
        y = self._filter.step(x, self._measured)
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
        new_output = self._filter.step(x, self._measured)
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
