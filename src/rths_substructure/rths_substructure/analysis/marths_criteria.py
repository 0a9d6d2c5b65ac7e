"""The maRTHS benchmark's criteria J1-J10, exactly as its evaluation script computes them.

With ``S(a, b) = std(a - b) / std(b) 100`` (the sample standard deviation, mean removed) and
``P(a, b) = max|a - b| / max|b| 100``, over the whole record (its zero padding included):

* J1 (ms), per actuator: the delay of the measured stroke behind its target, MATLAB's
  ``finddelay`` (:func:`find_delay`) over the loop period; J4 is the same figure (the
  benchmark's code computes J4 as J1);
* J2, J3 (%), per actuator: ``S`` and ``P`` of the measured stroke against the target;
* J5, J6 (%), for ``x`` and ``theta``: ``S`` and ``P`` of the interface pose estimated from the
  measured strokes against the numerical substructure's;
* J7, J9 (%): ``S`` and ``P`` of that estimate against the reference structure's;
* J8, J10 (%), for the second and third storeys' translation and rotation: ``S`` and ``P`` of
  the numerical substructure's against the reference's.

A run through the node graph (``marths`` mode) gives the same signals from its bag
(:func:`recorded_signals`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.contract import (
    MM_PER_M,
    TOPIC_COMMAND,
    TOPIC_DESIRED,
    TOPIC_FLOORS,
    TOPIC_MEASURED,
    ContractError,
    actuator_joint_names,
)
from rths_msgs_py.errors import RthsError
from rths_msgs_py.models.marths_specimen import INTERFACE_JOINTS
from rths_substructure.dynamics.marths_frame import RECORDED_DOFS, REFERENCE_PREFIX
from rths_substructure.recording.recorded_run import RecordedRun

__all__ = [
    'MarthsCriteria',
    'MarthsCriteriaError',
    'find_delay',
    'marths_criteria',
    'recorded_signals',
]

CORRELATION_FLOOR = 1e-12
"""Below this normalised correlation a delay is set to 0 (``finddelay``'s round-off guard)."""


class MarthsCriteriaError(RthsError, ValueError):
    """Signals the criteria cannot be computed from; the message names the signal."""


def find_delay(reference: npt.ArrayLike, delayed: npt.ArrayLike) -> int:
    """MATLAB's ``finddelay(x, y)``: the lag of ``y`` behind ``x`` (samples, positive: late).

    The lag of the largest absolute cross-correlation normalised by ``sqrt(sum x^2 sum y^2)``,
    over every lag; of tied lags the smallest delay; 0 when the correlation is below
    :data:`CORRELATION_FLOOR`.
    """
    from scipy.signal import correlate, correlation_lags

    x = np.asarray(reference, dtype=float)
    y = np.asarray(delayed, dtype=float)
    norm = float(np.sqrt(np.sum(x * x) * np.sum(y * y)))
    if norm == 0.0:
        return 0
    correlation = np.abs(correlate(y, x, mode='full', method='fft')) / norm
    lags = correlation_lags(y.size, x.size, mode='full')
    peak = float(np.max(correlation))
    if peak < CORRELATION_FLOOR:
        return 0
    tied = lags[correlation >= peak * (1.0 - 1e-12)]
    return int(tied[np.argmin(np.abs(tied))])


def _nrms(a: FloatArray, b: FloatArray) -> float:
    return float(np.std(a - b, ddof=1) / np.std(b, ddof=1) * 100.0)


def _peak(a: FloatArray, b: FloatArray) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)) * 100.0)


@dataclass(frozen=True, kw_only=True)
class MarthsCriteria:
    """J1-J10 of one trial: tuples per component (actuators 1, 2; ``x``, ``theta``; storeys)."""

    j1_ms: tuple[float, float]
    j2_pct: tuple[float, float]
    j3_pct: tuple[float, float]
    j4_ms: tuple[float, float]
    j5_pct: tuple[float, float]
    j6_pct: tuple[float, float]
    j7_pct: tuple[float, float]
    j8_pct: tuple[float, float, float, float]
    j9_pct: tuple[float, float]
    j10_pct: tuple[float, float, float, float]

    def as_dict(self) -> dict[str, tuple[float, ...]]:
        """``{'J1': (...), ...}``."""
        return {name.split('_')[0].upper(): getattr(self, name) for name in self.__annotations__}


SIGNALS = (
    'target_mm',
    'measured_mm',
    'estimate',
    'numerical',
    'reference',
    'numerical_storeys',
    'reference_storeys',
)


def marths_criteria(signals: Mapping[str, npt.ArrayLike], *, rate_hz: float) -> MarthsCriteria:
    """J1-J10 from one trial's logged signals, each ``(steps, components)``.

    ``target_mm``, ``measured_mm``: the two actuators' target and measured strokes (mm);
    ``estimate``: the pose ``(x mm, theta rad)`` estimated from the measured strokes;
    ``numerical``, ``reference``: the interface pose of the numerical substructure and of the
    reference (mm, rad); ``numerical_storeys``, ``reference_storeys``: the second and third
    storeys' ``(x2 m, theta2 rad, x3 m, theta3 rad)``.

    Raises:
        MarthsCriteriaError: A signal missing, of another length or width, not finite, or flat
            (a criterion would divide by zero).

    """
    widths = {
        'target_mm': 2,
        'measured_mm': 2,
        'estimate': 2,
        'numerical': 2,
        'reference': 2,
        'numerical_storeys': 4,
        'reference_storeys': 4,
    }
    arrays: dict[str, FloatArray] = {}
    for name in SIGNALS:
        if name not in signals:
            msg = f'{name}: missing'
            raise MarthsCriteriaError(msg)
        a = np.asarray(signals[name], dtype=float)
        if a.ndim != 2 or a.shape[1] != widths[name] or not np.all(np.isfinite(a)):
            msg = f'{name}: expected finite values, {widths[name]} per step, got shape {a.shape}'
            raise MarthsCriteriaError(msg)
        if arrays and a.shape[0] != next(iter(arrays.values())).shape[0]:
            msg = f'{name}: {a.shape[0]} steps, target_mm has {arrays["target_mm"].shape[0]}'
            raise MarthsCriteriaError(msg)
        if np.any(np.ptp(a, axis=0) == 0.0) and name not in ('measured_mm', 'estimate'):
            msg = f'{name}: a component does not move, so a criterion against it is undefined'
            raise MarthsCriteriaError(msg)
        arrays[name] = a
    target, measured = arrays['target_mm'], arrays['measured_mm']
    estimate, numerical, reference = arrays['estimate'], arrays['numerical'], arrays['reference']
    num_storeys, ref_storeys = arrays['numerical_storeys'], arrays['reference_storeys']
    delays = (
        find_delay(target[:, 0], measured[:, 0]) / rate_hz * 1000.0,
        find_delay(target[:, 1], measured[:, 1]) / rate_hz * 1000.0,
    )
    return MarthsCriteria(
        j1_ms=delays,
        j2_pct=_two(_nrms, measured, target),
        j3_pct=_two(_peak, measured, target),
        j4_ms=delays,
        j5_pct=_two(_nrms, estimate, numerical),
        j6_pct=_two(_peak, estimate, numerical),
        j7_pct=_two(_nrms, estimate, reference),
        j8_pct=_four(_nrms, num_storeys, ref_storeys),
        j9_pct=_two(_peak, estimate, reference),
        j10_pct=_four(_peak, num_storeys, ref_storeys),
    )


Measure = Callable[[FloatArray, FloatArray], float]


def _two(measure: Measure, a: FloatArray, b: FloatArray) -> tuple[float, float]:
    return measure(a[:, 0], b[:, 0]), measure(a[:, 1], b[:, 1])


def _four(measure: Measure, a: FloatArray, b: FloatArray) -> tuple[float, float, float, float]:
    first, second = _two(measure, a[:, :2], b[:, :2])
    third, fourth = _two(measure, a[:, 2:], b[:, 2:])
    return first, second, third, fourth


def recorded_signals(run: RecordedRun) -> dict[str, FloatArray]:
    """The criteria's signals of a ``marths``-mode run from its bag, on its step grid.

    The targets, commands and measured strokes (mm) from the loop topics; the estimated pose
    and the interface forces from the measurement (the specimen's displacement at the
    interface DOFs is the pose the controller estimated); the numerical substructure's and the
    reference's interface and storeys from ``/rths/floors``. ``nan`` where a step is missing.

    Raises:
        MarthsCriteriaError: Not a multi-actuator run, or a topic or joint missing (named).

    """
    if not run.multi_axial:
        msg = f'{run.path}: not a maRTHS run (substructure mode {run.run_info.get("mode")!r})'
        raise MarthsCriteriaError(msg)
    n = run.steps_run
    for topic in (TOPIC_DESIRED, TOPIC_COMMAND, TOPIC_MEASURED, TOPIC_FLOORS):
        if topic not in run.channels:
            msg = f'{run.path}: {topic}: no message recorded'
            raise MarthsCriteriaError(msg)
    grid = {topic: series.on_grid(n) for topic, series in run.channels.items()}
    actuators = actuator_joint_names(int(run.run_info.get('channels', 2)))
    try:
        measured = grid[TOPIC_MEASURED]
        specimen = measured.columns(INTERFACE_JOINTS[:2])
        floors = grid[TOPIC_FLOORS]
        numerical = floors.columns(RECORDED_DOFS)
        reference = floors.columns([REFERENCE_PREFIX + dof for dof in RECORDED_DOFS])
        return {
            'target_mm': MM_PER_M * grid[TOPIC_DESIRED].columns(actuators),
            'command_mm': MM_PER_M * grid[TOPIC_COMMAND].columns(actuators),
            'measured_mm': MM_PER_M * measured.columns(actuators),
            'estimate': np.column_stack([MM_PER_M * specimen[:, 0], -specimen[:, 1]]),
            'forces': measured.columns(INTERFACE_JOINTS, 'effort'),
            'numerical': np.column_stack([MM_PER_M * numerical[:, 0], -numerical[:, 1]]),
            'reference': np.column_stack([MM_PER_M * reference[:, 0], -reference[:, 1]]),
            'numerical_storeys': numerical[:, 2:],
            'reference_storeys': reference[:, 2:],
        }
    except ContractError as err:
        msg = f'{run.path}: {err}'
        raise MarthsCriteriaError(msg) from None
