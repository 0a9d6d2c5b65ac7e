"""The vRTHS benchmark's evaluation criteria J1-J9 (Silva, Gomez, Dyke et al., MSSP 2020).

As the benchmark package's ``F4_evaluation.m`` computes them, in its order (the paper's
equations order J5-J9 differently; its Table 3 follows this order). ``y1`` is the target (the
numerical DOF 1), ``x_m`` the measured displacement, ``x_r`` the reference (the whole structure
alone), ``y2, y3`` the numerical DOFs 2 and 3, ``std`` the sample standard deviation
(``ddof=1``):

* J1, time delay: ``dt (k* - 1)`` where ``k*`` (1-based) maximises the correlation coefficient
  of ``x_m[k:]`` and ``y1[:end-k+1]`` over ``k = 1..50``, i.e. lag ``k - 1`` samples (``k = 1``
  is lag 0, the whole series); in ms, rounded to 0.1 ms (half away from zero).
* J2 = 100 std(x_m - y1) / std(y1), J3 = 100 max|x_m - y1| / max|y1|: tracking.
* J4 = 100 std(x_m - x_r1) / std(x_r1), J5 = 100 max|x_m - x_r1| / max|x_r1|: floor 1.
* J6, J7 = 100 std(y_i - x_ri) / std(x_ri) for floors 2 and 3.
* J8, J9 = 100 max|y_i - x_ri| / max|x_ri| for floors 2 and 3.

J2-J9 are percentages, not rounded.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import numpy.typing as npt

from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.errors import RthsError

__all__ = ['J1_LAGS', 'VrthsCriteria', 'VrthsCriteriaError', 'time_delay_ms', 'vrths_criteria']

J1_LAGS = 50
"""``k = 1..50`` in J1: lags of 0 to 49 samples."""
FLOORS = 3


class VrthsCriteriaError(RthsError, ValueError):
    """Signals the criteria cannot be computed from; the message names the argument."""


@dataclass(frozen=True, kw_only=True)
class VrthsCriteria:
    """J1 (ms, rounded to 0.1) and J2-J9 (%, unrounded) of one benchmark run."""

    j1_ms: float
    j2_pct: float
    j3_pct: float
    j4_pct: float
    j5_pct: float
    j6_pct: float
    j7_pct: float
    j8_pct: float
    j9_pct: float

    def as_json(self) -> dict[str, float]:
        """``{'j1_ms': ..., 'j2_pct': ..., ..., 'j9_pct': ...}``."""
        return {key: float(value) for key, value in asdict(self).items()}


def _round_half_away(value: float, digits: int) -> float:
    """``value`` rounded to ``digits`` decimals, halves away from zero (MATLAB's ``round``)."""
    scale = 10.0**digits
    return math.copysign(math.floor(abs(value) * scale + 0.5) / scale, value)


def time_delay_ms(
    target: npt.ArrayLike, measured: npt.ArrayLike, *, rate_hz: float, lags: int = J1_LAGS
) -> float:
    """J1: the lag (ms, rounded to 0.1) at which ``measured`` best correlates with ``target``.

    For ``k = 1..lags`` (1-based, as the package) the correlation coefficient of
    ``measured[k-1:]`` and ``target[:n-k+1]`` (0-based slices); the first ``k`` of the largest
    gives ``1000 (k* - 1) / rate_hz`` ms. A series shorter than ``lags + 1`` samples uses the
    lags it has (at least two samples overlap).

    Raises:
        VrthsCriteriaError: Fewer than 3 samples, or a constant series (no lag with a
            defined correlation).

    """
    y1 = np.asarray(target, dtype=float)
    xm = np.asarray(measured, dtype=float)
    n = y1.size
    if n < 3 or xm.size != n:
        msg = f'target, measured: need the same length of at least 3, got {n} and {xm.size}'
        raise VrthsCriteriaError(msg)
    for name, value in (('target', y1), ('measured', xm)):
        if np.ptp(value) == 0:
            msg = f'{name}: constant, no correlation to find the delay by (J1)'
            raise VrthsCriteriaError(msg)
    rho = np.full(min(lags, n - 1), np.nan)
    for lag in range(rho.size):
        a, b = xm[lag:], y1[: n - lag]
        if np.std(a) > 0 and np.std(b) > 0:
            rho[lag] = np.corrcoef(a, b)[0, 1]
    if np.all(np.isnan(rho)):
        msg = 'measured, target: constant over every lag, no delay to find (J1)'
        raise VrthsCriteriaError(msg)
    k_star = int(np.nanargmax(rho)) + 1
    return _round_half_away(1000.0 * (k_star - 1) / rate_hz, 1)


def _ratio_std(error: FloatArray, base: FloatArray, name: str) -> float:
    den = float(np.std(base, ddof=1))
    if den == 0:
        msg = f'{name}: zero standard deviation, the criterion is undefined'
        raise VrthsCriteriaError(msg)
    return 100.0 * float(np.std(error, ddof=1)) / den


def _ratio_peak(error: FloatArray, base: FloatArray, name: str) -> float:
    den = float(np.max(np.abs(base)))
    if den == 0:
        msg = f'{name}: zero everywhere, the criterion is undefined'
        raise VrthsCriteriaError(msg)
    return 100.0 * float(np.max(np.abs(error))) / den


def vrths_criteria(
    *,
    target: FloatArray,
    measured: FloatArray,
    reference: FloatArray,
    floors: FloatArray,
    rate_hz: float,
) -> VrthsCriteria:
    """J1-J9 of a benchmark run.

    Args:
        target: ``y1``, the target displacement per step (m), shape ``(steps,)``.
        measured: ``x_m``, the measured displacement per step (m), shape ``(steps,)``.
        reference: ``x_r``, the whole structure's floor displacements, shape ``(steps, 3)``.
        floors: The numerical substructure's floor displacements, shape ``(steps, 3)``
            (column 0 is ``y1``; J6-J9 use columns 1 and 2).
        rate_hz: Loop rate (``dt = 1 / rate_hz``).

    Raises:
        VrthsCriteriaError: Shapes that disagree, values that are not finite, a bad rate, or a
            reference signal with zero spread (the argument is named).

    """
    if not math.isfinite(rate_hz) or rate_hz <= 0:
        msg = f'rate_hz: must be a positive number, got {rate_hz!r}'
        raise VrthsCriteriaError(msg)
    y1 = np.asarray(target, dtype=float)
    xm = np.asarray(measured, dtype=float)
    xr = np.asarray(reference, dtype=float)
    y = np.asarray(floors, dtype=float)
    if y1.ndim != 1:
        msg = f'target: expected shape (steps,), got {y1.shape}'
        raise VrthsCriteriaError(msg)
    steps = y1.size
    for name, value, shape in (
        ('measured', xm, (steps,)),
        ('reference', xr, (steps, FLOORS)),
        ('floors', y, (steps, FLOORS)),
    ):
        if value.shape != shape:
            msg = f'{name}: expected shape {shape} like target, got {value.shape}'
            raise VrthsCriteriaError(msg)
    for name, value in (('target', y1), ('measured', xm), ('reference', xr), ('floors', y)):
        if not np.all(np.isfinite(value)):
            msg = f'{name}: values must be finite'
            raise VrthsCriteriaError(msg)
    return VrthsCriteria(
        j1_ms=time_delay_ms(y1, xm, rate_hz=rate_hz),
        j2_pct=_ratio_std(xm - y1, y1, 'target'),
        j3_pct=_ratio_peak(xm - y1, y1, 'target'),
        j4_pct=_ratio_std(xm - xr[:, 0], xr[:, 0], 'reference[:, 0]'),
        j5_pct=_ratio_peak(xm - xr[:, 0], xr[:, 0], 'reference[:, 0]'),
        j6_pct=_ratio_std(y[:, 1] - xr[:, 1], xr[:, 1], 'reference[:, 1]'),
        j7_pct=_ratio_std(y[:, 2] - xr[:, 2], xr[:, 2], 'reference[:, 2]'),
        j8_pct=_ratio_peak(y[:, 1] - xr[:, 1], xr[:, 1], 'reference[:, 1]'),
        j9_pct=_ratio_peak(y[:, 2] - xr[:, 2], xr[:, 2], 'reference[:, 2]'),
    )
