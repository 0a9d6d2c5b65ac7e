"""Switching compensators while a test runs, without a bump in the command.

A :class:`SwitchingCompensator` applies the active design step by step and keeps the recent
history of its input. A new design takes effect at a step boundary (:meth:`request`, then the
next :meth:`step`; or :meth:`schedule`, at a step named in advance):

1. Warm start: the new filter is run over the input history from rest, so its state is the one
   it would have had if it had been running (exact once the history outlasts the filter's
   memory: an FIR's taps, an IIR's slowest pole). This is done by :meth:`request` (or
   :meth:`schedule`) on the caller's thread (a parameter callback, the designer's callback),
   not on the loop's: the step that takes the new filter only runs it over the inputs that
   came since (an adaptive law is primed again on the history, which is cheap), so a switch
   does not hold a step up.
2. Blend: the two filters' outputs for the switching step still differ (they are different
   filters), so the difference is added to the new output and faded out with a raised cosine
   over ``blend_steps``; the command is continuous at the switch and equals the new filter's
   output after the blend.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rths_compensator.design.compensator_design import CompensatorDesign
from rths_compensator.runtime.compensator import Compensator


@dataclass(frozen=True)
class _Prepared:
    """A requested design, built and warmed up on the history up to step ``since``."""

    compensator: Compensator
    summary: dict[str, Any]
    since: int
    at_step: int = 0  # not taken before this step
    ticket: int = 0


@dataclass(frozen=True)
class Snapshot:
    """The input history up to step ``since``, and the requests made by then."""

    history: np.ndarray = field(repr=False)
    since: int
    tickets: int


@dataclass(frozen=True, kw_only=True)
class SwitchEvent:
    """A switch that took effect: at ``step``, from ``old`` to ``new`` (design summaries)."""

    step: int
    old: dict[str, Any]
    new: dict[str, Any]
    offset: float = field(default=0.0)

    def as_status(self) -> dict[str, Any]:
        """The payload announced on ``/rths/compensator/state``."""
        return {
            'step': self.step,
            **self.new,
            'previous': self.old.get('type'),
            'previous_design': self.old,
            'bump_m': self.offset,
        }


class SwitchingCompensator:
    """The active compensator, switchable at a step boundary without a bump.

    Args:
        design: The first design.
        history_steps: Input samples kept for the warm start.
        blend_steps: Steps over which the switching offset fades out (0: no blend).

    """

    def __init__(
        self, design: CompensatorDesign, *, history_steps: int = 4096, blend_steps: int = 102
    ) -> None:
        self.compensator = Compensator(design)
        self._history = np.zeros(max(1, history_steps))
        self._filled = 0  # samples written to the history so far (capped at its size)
        self._head = 0
        self.blend_steps = max(0, blend_steps)
        self._pending: _Prepared | None = None
        self._lock = threading.Lock()  # requests come from another thread than the steps
        self._tickets = 0  # requests so far: a later request replaces an earlier one
        self._warming = 0  # requests whose warm start is still being made
        self._offset = 0.0
        self._blend_left = 0
        self._measured = 0.0
        self.step_index = 0

    @property
    def uses_measurement(self) -> bool:
        """Whether the next step needs the last measurement (the active or pending design's)."""
        pending = self._pending  # one reference read: no lock needed
        return self.compensator.uses_measurement or (
            pending is not None and pending.compensator.design.needs_measurement
        )

    @property
    def design(self) -> CompensatorDesign:
        """The active design."""
        return self.compensator.design

    @property
    def switching_pending(self) -> bool:
        """Whether a switch is pending or its warm start is being made."""
        return self._pending is not None or self._warming > 0

    def request(self, design: CompensatorDesign) -> bool:
        """Switch to ``design`` at the next step (a later request replaces an earlier one).

        A change of a parameter the running type does not use (``n_taps`` under ZPETC) gives
        the filter already running: that is no switch, and it drops a pending one.

        Returns:
            Whether a switch is pending now (``False``: ``design`` is the running filter, the
            same type, ``num``, ``den`` and adaptive law).

        """
        with self._lock:  # the step takes a pending design and swaps under the same lock
            active = self.compensator.design
            same = (
                design.type == active.type
                and np.array_equal(design.num, active.num)
                and np.array_equal(design.den, active.den)
                and design.adaptation == active.adaptation  # an adaptive law's settings too
                and _retuning_settings(design) == _retuning_settings(active)
            )
            self._tickets += 1
            ticket = self._tickets
            if same:
                self._pending = None
                return False
            history, since = self._history_in_order().copy(), self.step_index
            self._warming += 1
        try:
            self._prepare(design, history=history, since=since, at_step=0, ticket=ticket)
        finally:
            with self._lock:
                self._warming -= 1
        return True

    def snapshot(self) -> Snapshot:
        """The input history so far (a copy), for a switch prepared later on another thread."""
        with self._lock:
            return Snapshot(
                history=self._history_in_order().copy(),
                since=self.step_index,
                tickets=self._tickets,
            )

    def schedule(
        self,
        design: CompensatorDesign,
        *,
        snapshot: Snapshot,
        at_step: int,
        replacing: CompensatorDesign,
    ) -> int:
        """Switch from ``replacing`` to ``design`` at step ``at_step``, warmed up on ``snapshot``.

        For a switch decided in advance (an adaptive FIR's redesign): the warm start is made
        here, on the caller's thread, from the history as it was at ``snapshot.since``, so the
        switch is the same whichever step this runs at. Nothing is scheduled if ``replacing``
        is no longer running, another switch is pending, or any request came since the
        snapshot: a user's switch is never overridden.

        Returns:
            The switch's ticket (:attr:`pending_ticket` while it is pending), 0 if refused.

        """
        with self._lock:
            if (
                self._tickets != snapshot.tickets
                or self._warming
                or self._pending is not None
                or self.compensator.design is not replacing
            ):
                return 0
            self._tickets += 1
            ticket = self._tickets
        stored = self._prepare(
            design, history=snapshot.history, since=snapshot.since, at_step=at_step, ticket=ticket
        )
        return ticket if stored else 0

    def cancel(self, ticket: int) -> bool:
        """Drop the pending switch of ``ticket`` (a scheduled one), if it has not happened."""
        with self._lock:
            if self._pending is None or self._pending.ticket != ticket:
                return False
            self._pending = None
            return True

    @property
    def pending_ticket(self) -> int:
        """The ticket of the switch pending now (0: none)."""
        pending = self._pending
        return 0 if pending is None else pending.ticket

    def _prepare(
        self,
        design: CompensatorDesign,
        *,
        history: np.ndarray,
        since: int,
        at_step: int,
        ticket: int,
    ) -> bool:
        """Warm ``design`` up and make it the pending switch; whether it was stored."""
        new = Compensator(design)  # built and warmed up here, off the loop's thread
        new.prime(history)
        prepared = _Prepared(
            compensator=new, summary=design.summary(), since=since, at_step=at_step, ticket=ticket
        )
        with self._lock:
            if ticket == self._tickets:  # no later request came meanwhile
                self._pending = prepared
                return True
            return False

    def _history_in_order(self) -> np.ndarray:
        n = self._filled
        if n < self._history.size:
            return self._history[:n]
        return np.roll(self._history, -self._head)

    def _switch(
        self, prepared: _Prepared, x: float, old_output: float
    ) -> tuple[float, SwitchEvent]:
        new = prepared.compensator
        came_since = self.step_index - prepared.since  # inputs after its warm start
        if came_since and (new.law is not None or came_since >= self._history.size):
            new.prime(self._history_in_order())  # a law: primed again (cheap); or too late
        elif came_since:
            new.advance(self._history_in_order()[-came_since:])
        new_output = new.step(x, self._measured)
        event = SwitchEvent(
            step=self.step_index,
            old=self.compensator.design.summary(),
            new=prepared.summary,
            offset=old_output - new_output,
        )
        self.compensator = new
        self._offset = event.offset
        self._blend_left = self.blend_steps
        return new_output, event

    def step(self, x: float, measured: float = 0.0) -> tuple[float, SwitchEvent | None]:
        """The command for this step's desired displacement, and the switch made at it.

        ``measured`` is the last measurement (that of the previous step's command); only a
        feedback design uses it.
        """
        event = None
        self._measured = measured
        y = self.compensator.step(x, measured)
        pending = self._pending
        if pending is not None and pending.at_step <= self.step_index:
            with self._lock:  # taken only if still due (a request may have replaced it)
                prepared = self._pending
                if prepared is not None and prepared.at_step <= self.step_index:
                    self._pending = None
                else:
                    prepared = None
            if prepared is not None:
                y, event = self._switch(prepared, x, y)
        if self._blend_left > 0:
            y += self._offset * blend_weight(self.blend_steps - self._blend_left, self.blend_steps)
            self._blend_left -= 1
        self._history[self._head] = x
        self._head = (self._head + 1) % self._history.size
        self._filled = min(self._filled + 1, self._history.size)
        self.step_index += 1
        return y, event


def blend_weight(done: int, steps: int) -> float:
    """The share of a switch's offset still added ``done`` steps after it, of ``steps``.

    A raised cosine from 1 at the switching step (the command is then the old filter's
    output) to 0 once the blend is over.
    """
    return float(0.5 + 0.5 * np.cos(np.pi * done / steps))


def _retuning_settings(design: CompensatorDesign) -> tuple[Any, ...] | None:
    """An adaptive FIR's settings (not its model): a change of them is a switch."""
    r = design.retuning
    return None if r is None else (r.interval_s, r.window_s, r.min_improvement, r.apply_s)
