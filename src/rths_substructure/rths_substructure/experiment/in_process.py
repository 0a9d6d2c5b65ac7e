"""The whole loop in one process: the same cores the nodes run, without DDS in between.

A lock-step run through the node graph and :func:`run_tracking` (or :func:`run_structure`)
give the same numbers, because each step performs the same arithmetic in the same order: the
compensator turns the desired displacement into the command, the actuator holds the command for
one interval and measures, and in structure mode the numerical substructure takes the measured
force and gives the next desired displacement.

An actuator-tracking test whose compensator is a fixed filter (its commands do not depend on the
measurements, and nothing switches or retunes it: :func:`fixed_filter`) and whose specimen is
linear and does not change is simulated whole: the commands
are the compensator's output for the whole desired history, and the actuator simulates the whole
record at once (:meth:`~rths_actuator_sim.simulator.ActuatorSimulator.run`), with the stepped
run's numbers to round-off. :attr:`LoopRecord.simulation` says which way a run went.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt

from rths_actuator_sim.limits import Trip
from rths_actuator_sim.simulator import ActuatorSimulator
from rths_compensator.runtime.compensator import Compensator
from rths_compensator.runtime.retuning import RetuningCompensator
from rths_msgs_py.arrays import FloatArray
from rths_substructure.dynamics.integrators import IntegrationError


class SteppedCompensator(Protocol):
    """A running compensator the loop steps.

    A :class:`~rths_compensator.runtime.compensator.Compensator`, or the node's own
    :class:`~rths_compensator.runtime.retuning.RetuningCompensator` (an adaptive FIR).
    """

    def step(self, desired: float, measured: float = 0.0) -> float:
        """The command for this step's desired displacement (and the last measurement)."""


class SteppedSubstructure(Protocol):
    """A numerical substructure the loop steps.

    The frame's (structure mode) or the benchmark's partitioned frame
    (:class:`~rths_substructure.dynamics.partitioned.PartitionedLoop`).
    """

    @property
    def steps(self) -> int:
        """Steps of the test."""

    @property
    def rate_hz(self) -> float:
        """The loop rate."""

    def desired(self) -> float:
        """The displacement to impose at the current step."""

    def advance(self, force: float) -> float:
        """Close the current step with its measured force; return the next displacement."""


WHOLE_RECORD = 'simulated whole-record (linear plant, fixed specimen)'
""":attr:`LoopRecord.simulation` of a run simulated at once."""


@dataclass(frozen=True, kw_only=True)
class LoopRecord:
    """Every step's signals of a run (SI units), up to a trip or an integration failure.

    ``simulation`` says how the run was simulated: :data:`WHOLE_RECORD`, or ``stepped (why)``.
    """

    rate_hz: float
    desired: FloatArray
    command: FloatArray
    displacement: FloatArray
    velocity: FloatArray
    force: FloatArray
    trip: Trip | None = None
    error: str = ''
    simulation: str = ''

    @property
    def steps(self) -> int:
        """Steps run."""
        return int(self.desired.size)


def fixed_filter(compensator: SteppedCompensator) -> Compensator | None:
    """The fixed filter ``compensator`` applies over a whole in-process test, if it is one.

    A :class:`Compensator` is; a running compensator is while it has taken no step, has no
    switch pending and does not retune (in process no one else switches it):
    :meth:`~rths_compensator.runtime.retuning.RetuningCompensator.fixed_filter`.
    """
    if isinstance(compensator, Compensator):
        return compensator
    if isinstance(compensator, RetuningCompensator):
        return compensator.fixed_filter()
    return None


def why_stepped(compensator: SteppedCompensator, actuator: ActuatorSimulator, steps: int) -> str:
    """Why a tracking test of ``steps`` steps is stepped ('' when it is simulated whole)."""
    fixed = fixed_filter(compensator)
    if fixed is None:
        return 'a running compensator that has stepped, has a switch pending or retunes'
    if fixed.uses_measurement:
        return f'a {fixed.design.type} compensator that uses the measurement'
    return actuator.why_stepped(steps)


def run_tracking(
    desired: npt.ArrayLike,
    *,
    compensator: SteppedCompensator,
    actuator: ActuatorSimulator,
    rate_hz: float,
    whole_record: bool = True,
) -> LoopRecord:
    """Run an actuator-tracking test in this process, up to an interlock trip.

    A trip at step k ends the run as in the node graph: steps ``0..k-1`` are kept. A test
    :func:`why_stepped` finds no reason to step is simulated whole (the numbers of the stepped
    run; after a trip the compensator has filtered the whole desired history).

    Args:
        desired: The desired displacement of every step (m).
        compensator: The running compensator.
        actuator: The actuator simulator.
        rate_hz: The loop rate.
        whole_record: Simulate the test whole where it can be (``False``: always step).

    """
    d = np.asarray(desired, dtype=float).reshape(-1)
    reason = why_stepped(compensator, actuator, d.size) if whole_record else 'asked to step'
    if not reason:
        fixed = fixed_filter(compensator)
        assert fixed is not None  # a fixed filter: why_stepped
        commands = fixed.filter(d)
        series = actuator.run(commands, whole_record=True)
        steps = series.displacement.size
        return LoopRecord(
            rate_hz=rate_hz,
            desired=d[:steps],
            command=commands[:steps],
            displacement=series.displacement,
            velocity=series.velocity,
            force=series.force,
            trip=series.trip,
            simulation=WHOLE_RECORD,
        )
    out = np.empty((4, d.size))
    trip = None
    steps = d.size
    measured = 0.0  # the last measurement: that of the previous step's command
    for k, x_d in enumerate(d):
        u = compensator.step(float(x_d), measured)
        m = actuator.step(u)
        if isinstance(m, Trip):
            trip, steps = m, k
            break
        out[:, k] = (u, m.displacement, m.velocity, m.force)
        measured = m.displacement
    return LoopRecord(
        rate_hz=rate_hz,
        desired=d[:steps],
        command=out[0, :steps],
        displacement=out[1, :steps],
        velocity=out[2, :steps],
        force=out[3, :steps],
        trip=trip,
        simulation=f'stepped ({reason})',
    )


def run_structure(
    substructure: SteppedSubstructure,
    *,
    compensator: SteppedCompensator,
    actuator: ActuatorSimulator,
) -> LoopRecord:
    """Run an RTHS test step by step in this process.

    An interlock trip at step k keeps steps ``0..k-1``; a numerical substructure that becomes
    non-finite after step k's measurement keeps steps ``0..k`` and says why in ``error``.
    """
    steps = substructure.steps
    out = np.empty((5, steps))
    trip, error, done = None, '', steps
    x_d = substructure.desired()
    measured = 0.0  # the last measurement: that of the previous step's command
    for k in range(steps):
        u = compensator.step(x_d, measured)
        m = actuator.step(u)
        measured = m.displacement if not isinstance(m, Trip) else measured
        if isinstance(m, Trip):
            trip, done = m, k
            break
        out[:, k] = (x_d, u, m.displacement, m.velocity, m.force)
        try:
            x_d = substructure.advance(m.force)
        except IntegrationError as err:
            error, done = str(err), k + 1
            break
    return LoopRecord(
        rate_hz=substructure.rate_hz,
        desired=out[0, :done],
        command=out[1, :done],
        displacement=out[2, :done],
        velocity=out[3, :done],
        force=out[4, :done],
        trip=trip,
        error=error,
        simulation='stepped (the numerical substructure closes the loop)',
    )
