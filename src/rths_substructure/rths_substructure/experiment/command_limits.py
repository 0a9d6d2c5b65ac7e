"""The command limits of a test, derived from what the test plans to impose.

A lab's controller has limits on the command (displacement, velocity, step-to-step jump) set
for each test from its expected motion; a compensator that misbehaves (a run-time redesign
far from sensible values, a wrong model) then trips the interlock before the specimen is
driven far past the test. rths derives them from the planned interface displacement (the
desired signal of a tracking test, the reference response of a structure test) unless the
experiment file sets them (``actuator_sim.command_limits.*``), and the in-process run and the
node graph apply the same values.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rths_actuator_sim.limits import COMMAND_VELOCITY_WINDOW_S
from rths_substructure.dynamics.signals import SampleArray, SignalSamples, blocks_of
from rths_substructure.plans import (
    MarthsPlan,
    PartitionedPlan,
    SignalPlan,
    StructurePlan,
    TestPlan,
)

MARGINS: dict[str, float] = {'displacement_m': 3.0, 'velocity_m_s': 10.0, 'step_m': 10.0}
"""Each limit as a multiple of the planned motion's peak. A compensator's command leads and
amplifies the desired displacement, and a high-gain one (the paper's FIR) amplifies a broadband
signal's steps several times (up to about 7 at a BLWN test's start, measured); a run-away
(a command 8 times the test, a 14 mm jump within 12 ms) is far beyond them."""

FLOORS: dict[str, float] = {'displacement_m': 2e-3, 'velocity_m_s': 0.1, 'step_m': 1e-3}
"""The least of each limit (m, m/s, m). Sensor noise through a high-gain compensator moves a
command by up to a tenth of a millimetre a step, 0.01 m/s over 10 ms, where the planned motion
is still (the vRTHS benchmark's sample controller, measured); these floors are ten times that,
and still far below a run-away's (1.1 m/s in the case that asked for the limits)."""


def planned_displacement(plan: TestPlan) -> SignalSamples:
    """The interface displacement the test plans to impose, per step (read by range)."""
    if isinstance(plan, SignalPlan):
        return plan.source
    if isinstance(plan, StructurePlan):  # the monolithic frame, solved exactly (fast)
        return SampleArray(values=plan.setup.exact_reference())
    if isinstance(plan, PartitionedPlan):
        return SampleArray(values=plan.reference.displacement)
    msg = f'no planned displacement for a {type(plan).__name__}'
    raise TypeError(msg)


BLOCK = 1 << 18
"""Samples read at a time when a plan's motion is measured: a long one is never held whole."""


def planned_peaks(plan: TestPlan) -> dict[str, float]:
    """The planned motion's peaks, read block by block.

    Its displacement, its velocity over the command-velocity window (from rest before step 0)
    and its step-to-step jump (from 0 before step 0).
    """
    window = max(1, round(COMMAND_VELOCITY_WINDOW_S * plan.rate_hz))
    before = np.zeros(window)  # the motion's last ``window`` samples before a block: at rest
    peaks = dict.fromkeys(MARGINS, 0.0)
    for x in blocks_of(planned_displacement(plan), BLOCK):
        rest = np.r_[before, x]
        peaks['displacement_m'] = max(peaks['displacement_m'], float(np.max(np.abs(x))))
        peaks['velocity_m_s'] = max(
            peaks['velocity_m_s'], float(np.max(np.abs(rest[window:] - rest[:-window])))
        )
        peaks['step_m'] = max(peaks['step_m'], float(np.max(np.abs(np.diff(rest[-x.size - 1 :])))))
        before = rest[-window:]
    peaks['velocity_m_s'] *= plan.rate_hz / window
    return peaks


def derived_command_limits(plan: TestPlan, given: dict[str, Any]) -> dict[str, float]:
    """The ``command_limits.*`` parameters the file leaves at 0, derived from ``plan``.

    Returns:
        Only the derived values (what the file sets is kept as it is).

    """
    if not given.get('command_limits.enabled', True) or isinstance(plan, MarthsPlan):
        return {}  # (the maRTHS test bed has no command limits of its own)
    unset = [n for n in MARGINS if not float(given.get(f'command_limits.{n}', 0.0))]
    if not unset:
        return {}
    peaks = planned_peaks(plan)
    return {
        f'command_limits.{n}': float(f'{max(MARGINS[n] * peaks[n], FLOORS[n]):.4g}') for n in unset
    }
