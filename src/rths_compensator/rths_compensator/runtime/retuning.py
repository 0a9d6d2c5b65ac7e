"""The adaptive FIR: the plant re-identified while the test runs, the FIR redesigned on it.

A specimen that softens or stiffens moves the plant's delay by a millisecond or more, which no
fixed linear compensator absorbs. An FIR designed with ``adapt_interval_s > 0`` carries a
:class:`Retuning`: every ``interval_s`` the loop hands the last ``window_s`` of its commands
and measurements to a designer (in the node, the design worker process; in process, at once).
:func:`redesign` fits the ARX model of Eq. 4 with the running model's orders and delay to the
first part of the window, and compares it with the running model on the held-out rest, by
simulation error. Only a model that explains the held-out data better by ``min_improvement``
is designed for (the same FIR problem, Eqs. 6-14, gain bounds included), and only a design that
passes every check, the node's ``gain_limit`` included, is switched to, with the bumpless
switch of :mod:`rths_compensator.runtime.switching`.

The switch takes effect ``apply_s`` after the window ends, at a step fixed in advance: the
loop waits there for the designer if it has not answered, so that a lock-step run through the
node graph and the in-process run switch at the same step, with the same design, and give the
same numbers. The new filter is warmed up when the design comes back, on the designer's
thread, on the input history as it was when the window was handed over
(:meth:`SwitchingCompensator.schedule`), so the switching step only catches up with the inputs
since. A real-time run sets ``wait_for_design`` off (the node's
``adaptive.wait_for_design``): a redesign late for its step is then taken up at the first step
after it came back, and the loop never waits.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field, replace
from typing import Any, TypedDict, Unpack

import numpy as np

from rths_compensator.design.compensator_design import (
    CompensatorDesign,
    CompensatorError,
    Retuning,
    check_gain_limit,
)
from rths_compensator.identification.arx_fit import IdentificationError, IoRecord, fit_one
from rths_compensator.runtime.compensator import Compensator
from rths_compensator.runtime.switching import Snapshot, SwitchEvent, SwitchingCompensator
from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.models.arx import ArxModel, ModelError

HOLDOUT_FRACTION = 0.3
"""The last part of each window, held out to judge the new model against the running one."""


@dataclass(frozen=True, kw_only=True)
class RedesignRequest:
    """What the designer gets: the running design's retuning and the window of loop data.

    ``u[i]`` is a command the compensator sent, ``y[i]`` the displacement measured for it.
    """

    step: int
    retuning: Retuning
    rate_hz: float
    gain_limit: float
    u: FloatArray = field(repr=False)
    y: FloatArray = field(repr=False)


class _HeldOutErrors(TypedDict, total=False):
    """The held-out errors of a :class:`RedesignOutcome`, as its keyword arguments."""

    running_error: float | None
    new_error: float | None


@dataclass(frozen=True, kw_only=True)
class RedesignOutcome:
    """One re-identification: whether it is switched to, and why (announced and recorded).

    Attributes:
        step: The step whose window it fitted (the window ends before it).
        accepted: A design to switch to was made.
        reason: Why not, when it was not (empty when it was).
        running_error: The running model's held-out simulation error (relative RMS).
        new_error: The new model's (``None``: no stable model was fitted).
        design: The new design (``None`` unless accepted).
        seconds: How long the fit and the design took.

    """

    step: int
    accepted: bool
    reason: str = ''
    running_error: float | None = None
    new_error: float | None = None
    design: CompensatorDesign | None = field(default=None, repr=False)
    seconds: float = 0.0

    def as_status(self, *, taken_up_at: int | None = None) -> dict[str, Any]:
        """The payload announced on ``/rths/compensator/adaptation``."""
        out: dict[str, Any] = {
            'step': self.step,
            'taken_up_at': taken_up_at,
            'accepted': self.accepted,
            'reason': self.reason,
            'running_error': _finite(self.running_error),
            'new_error': _finite(self.new_error),
            'seconds': self.seconds,
        }
        if self.design is not None and self.design.retuning is not None:
            model = self.design.retuning.model
            out |= {
                'update': self.design.retuning.updates,
                'model': {'a': [float(v) for v in model.a], 'b': [float(v) for v in model.b]},
                'dc_gain': model.dc_gain,
            }
            out |= {k: v for k, v in self.design.report.items() if k.startswith('predicted_')}
        return out


def _finite(value: float | None) -> float | None:
    """``value``, or ``None`` where it is not finite (the payload is JSON)."""
    return value if value is not None and np.isfinite(value) else None


def fit_like(model: ArxModel, u: FloatArray, y: FloatArray) -> ArxModel:
    """The least-squares ARX model (Eq. 4) of ``model``'s orders and delay on ``u -> y``."""
    d = model.delay_steps
    shifted = np.r_[np.zeros(d), u[: u.size - d]] if d else u
    fitted = fit_one(
        [IoRecord(u=shifted, y=y, rate_hz=model.rate_hz, label='window')], na=model.na, nb=model.nb
    )
    return replace(fitted, delay_steps=d, name='retuned')


def simulation_error(model: ArxModel, u: FloatArray, y: FloatArray, *, start: int) -> float:
    """Relative RMS of ``y - model(u)`` from ``start`` on (simulated from rest at 0)."""
    simulated = model.simulate(u)
    scale = float(np.sqrt(np.mean(y[start:] ** 2)))
    if scale == 0.0:
        return float('inf')
    return float(np.sqrt(np.mean((y[start:] - simulated[start:]) ** 2)) / scale)


def redesign(request: RedesignRequest) -> RedesignOutcome:
    """Fit, judge and (when the new model is better) design on one window of loop data.

    Never raises for what the data or the design lead to: a refusal is an outcome, with the
    reason, and the running design stays.
    """
    started = time.perf_counter()
    retuning = request.retuning
    running = retuning.model
    split = round(request.u.size * (1.0 - HOLDOUT_FRACTION))

    def refused(reason: str, **errors: Unpack[_HeldOutErrors]) -> RedesignOutcome:
        return RedesignOutcome(
            step=request.step,
            accepted=False,
            reason=reason,
            seconds=time.perf_counter() - started,
            **errors,
        )

    running_error = simulation_error(running, request.u, request.y, start=split)
    if not np.isfinite(running_error):
        return refused('the held-out part of the window has no signal to judge on')
    try:
        new = fit_like(running, request.u[:split], request.y[:split])
    except (IdentificationError, ModelError, np.linalg.LinAlgError, ValueError) as err:
        return refused(f'fit: {err}', running_error=running_error)
    if not new.is_stable:
        return refused('the fitted model is unstable', running_error=running_error)
    new_error = simulation_error(new, request.u, request.y, start=split)
    errors: _HeldOutErrors = {'running_error': running_error, 'new_error': new_error}
    if not new_error <= (1.0 - retuning.min_improvement) * running_error:
        return refused(
            f'the new model does not explain the held-out data better by '
            f'{retuning.min_improvement:g} ({new_error:.4g} against {running_error:.4g})',
            **errors,
        )
    try:
        design = retuning.design(retuning.values, rate_hz=request.rate_hz, model=new)
        if request.gain_limit:
            check_gain_limit(design, request.gain_limit)
    except CompensatorError as err:
        return refused(f'design: {err}', **errors)
    updates = retuning.updates + 1
    design = replace(
        design,
        retuning=replace(design.retuning or retuning, updates=updates),
        report={**design.report, 'retune_update': updates, 'retune_window_step': request.step},
    )
    return RedesignOutcome(
        step=request.step,
        accepted=True,
        design=design,
        seconds=time.perf_counter() - started,
        **errors,
    )


Designer = Callable[[RedesignRequest], 'Future[RedesignOutcome]']
"""Runs :func:`redesign` somewhere and returns its future (the node: its design worker)."""


def design_now(request: RedesignRequest) -> Future[RedesignOutcome]:
    """The in-process designer: :func:`redesign` at once, on this thread.

    What it raises fails the future, as a worker's error does in the node.
    """
    future: Future[RedesignOutcome] = Future()
    try:
        future.set_result(redesign(request))
    except Exception as err:  # the same outcome in process as through the node's worker
        future.set_exception(err)
    return future


@dataclass
class _InFlight:
    """A redesign asked for: its switch is prepared on the designer's thread when it is back."""

    apply_at: int
    design: CompensatorDesign  # the running design it was asked for
    snapshot: Snapshot  # the input history at the ask, for the new filter's warm start
    future: Future[RedesignOutcome] | None = None
    outcome: RedesignOutcome | None = None
    ticket: int = 0
    ready: threading.Event = field(default_factory=threading.Event)


class RetuningCompensator:
    """The running compensator with the adaptive FIR's re-identification around it.

    The same object runs in process and in the compensator node. For any other design than an
    adaptive FIR it only passes the steps to its :class:`SwitchingCompensator`.

    Args:
        switching: The running compensator (switchable at run time).
        designer: Where redesigns run (default: at once, on this thread).
        gain_limit: The node's guard on a design's peak gain (0: none).
        min_gap_s: At least this long between two switches to a redesign (the rate limit).
        frozen: No re-identification while set.
        wait_for_design: At the switching step, wait for a redesign that has not come back
            (lock-step: the same numbers as in process); else take it up at the first step
            after it has come back (real time: the loop never waits).
        on_switch: Called with each switch that takes effect (a user's, or a redesign's).
        on_outcome: Called with each redesign's outcome at the step it is taken up.

    """

    def __init__(
        self,
        switching: SwitchingCompensator,
        *,
        designer: Designer = design_now,
        gain_limit: float = 0.0,
        min_gap_s: float = 0.0,
        frozen: bool = False,
        wait_for_design: bool = True,
        on_switch: Callable[[SwitchEvent], None] | None = None,
        on_outcome: Callable[[RedesignOutcome, int], None] | None = None,
    ) -> None:
        self.switching = switching
        self.designer = designer
        self.gain_limit = gain_limit
        self.min_gap_s = min_gap_s
        self.frozen = frozen
        self.wait_for_design = wait_for_design
        self.on_switch = on_switch
        self.on_outcome = on_outcome
        self.outcomes: deque[RedesignOutcome] = deque(maxlen=1000)
        self.switches: deque[SwitchEvent] = deque(maxlen=1000)
        self._u = np.zeros(0)  # command k and measurement k, in rings of one size (a window)
        self._y = np.zeros(0)
        self._pairs = 0  # complete (command, measurement) pairs written so far
        self._last_command: float | None = None
        self._in_flight: _InFlight | None = None
        self._last_switch = -(1 << 62)
        self.step_index = 0

    @property
    def design(self) -> CompensatorDesign:
        """The running design."""
        return self.switching.design

    @property
    def uses_measurement(self) -> bool:
        """Whether a step needs the last measurement (an adaptive FIR always does)."""
        return self.switching.uses_measurement or self.design.retuning is not None

    def fixed_filter(self) -> Compensator | None:
        """The filter this runs from now to the end of a test no one switches, if there is one.

        That is the design's :class:`Compensator`, while no step has been taken, no switch is
        pending and the design does not retune; ``None`` otherwise. A caller that runs the
        filter instead of :meth:`step` advances the filter, not this object's step count.
        """
        switching = self.switching
        if (
            self.step_index
            or switching.step_index
            or switching.switching_pending
            or self.design.retuning is not None
        ):
            return None
        return switching.compensator

    def request(self, design: CompensatorDesign) -> bool:
        """A user's switch (:meth:`SwitchingCompensator.request`).

        A redesign in flight for the design it replaces is refused when it comes back.
        """
        return self.switching.request(design)

    def _window(self, steps: int) -> tuple[FloatArray, FloatArray]:
        idx = np.arange(self._pairs - steps, self._pairs) % self._u.size
        return self._u[idx], self._y[idx]  # fancy indexing: copies

    def _hold(self, steps: int) -> None:
        """Rings of at least ``steps`` pairs (grown, in order, when a design's window is longer)."""
        if self._u.size >= steps:
            return
        kept = min(self._pairs, self._u.size)
        u, y = self._window(kept) if kept else (np.zeros(0), np.zeros(0))
        self._u, self._y = np.zeros(steps), np.zeros(steps)
        self._u[:kept], self._y[:kept] = u, y
        self._pairs = kept

    def _maybe_ask(self, retuning: Retuning) -> None:
        rate = self.design.rate_hz
        interval, window, apply = retuning.steps(rate)
        k = self.step_index
        self._hold(window)
        if self.frozen or self._in_flight is not None or k % interval or self._pairs < window:
            return
        if k + apply - self._last_switch < round(self.min_gap_s * rate):
            return
        u, y = self._window(window)
        request = RedesignRequest(
            step=k, retuning=retuning, rate_hz=rate, gain_limit=self.gain_limit, u=u, y=y
        )
        flight = _InFlight(
            apply_at=k + apply, design=self.design, snapshot=self.switching.snapshot()
        )
        self._in_flight = flight
        try:
            flight.future = self.designer(request)
        except Exception as err:  # a designer that cannot take it (its worker is gone)
            flight.future = Future()
            flight.future.set_exception(err)
        # when it is back (at once in process): the switch is warmed up on that thread
        flight.future.add_done_callback(lambda future: self._prepare(flight, future))

    def _prepare(self, flight: _InFlight, future: Future[RedesignOutcome]) -> None:
        """On the designer's thread: schedule the accepted design's switch for its step.

        Never raises, and always marks the flight ready (the loop may be waiting for it).
        """
        outcome: RedesignOutcome | None = None
        try:
            outcome = future.result()
            if outcome.accepted and outcome.design is not None:
                flight.ticket = self.switching.schedule(
                    outcome.design,
                    snapshot=flight.snapshot,
                    at_step=flight.apply_at,
                    replacing=flight.design,
                )
                if not flight.ticket:
                    outcome = _superseded(outcome)
        except Exception as err:  # a designer or a warm start that failed: refused, named
            reason = f'designer: {type(err).__name__}: {err}'
            outcome = RedesignOutcome(step=flight.snapshot.since, accepted=False, reason=reason)
        finally:
            if outcome is None:  # a BaseException on its way out: the loop must not hang
                outcome = RedesignOutcome(
                    step=flight.snapshot.since, accepted=False, reason='designer: interrupted'
                )
            flight.outcome = outcome
            flight.ready.set()

    def _take_up(self) -> None:
        """At the switching step (or the first after it, not waiting): announce the outcome."""
        flight = self._in_flight
        if flight is None or self.step_index < flight.apply_at:
            return
        if not self.wait_for_design and not flight.ready.is_set():
            return  # taken up at the first step after it has come back
        flight.ready.wait()  # here if the designer has not answered yet
        self._in_flight = None
        outcome = flight.outcome
        assert outcome is not None
        if outcome.accepted and not (
            self.switching.pending_ticket == flight.ticket or self.design is outcome.design
        ):
            outcome = _superseded(outcome)  # a user's switch replaced it before its step
        if outcome.accepted and self.frozen and self.switching.cancel(flight.ticket):
            outcome = replace(
                outcome, accepted=False, design=None, reason='frozen before its switching step'
            )
        self.outcomes.append(outcome)
        if self.on_outcome is not None:
            self.on_outcome(outcome, self.step_index)
        if outcome.accepted:
            self._last_switch = self.step_index

    def step(self, desired: float, measured: float = 0.0) -> float:
        """The command for this step (``measured``: the measurement of the previous command)."""
        if self._last_command is not None and self._u.size:
            i = self._pairs % self._u.size
            self._u[i], self._y[i] = self._last_command, measured
            self._pairs += 1
        if self.design.retuning is not None or self._in_flight is not None:
            self._take_up()
            if self.design.retuning is not None:
                self._maybe_ask(self.design.retuning)
        command, event = self.switching.step(desired, measured)
        if event is not None:
            self.switches.append(event)
            if self.on_switch is not None:
                self.on_switch(event)
        self._last_command = command
        self.step_index += 1
        return command

    def close(self) -> None:
        """Drop a redesign in flight (its result is not waited for)."""
        flight, self._in_flight = self._in_flight, None
        if flight is not None and flight.future is not None:
            flight.future.cancel()


def _superseded(outcome: RedesignOutcome) -> RedesignOutcome:
    return replace(outcome, accepted=False, design=None, reason='the design was changed meanwhile')
