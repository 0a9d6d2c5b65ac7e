"""``ats``: the adaptive time series compensator (Chae, Kazemibidokhti & Ricles 2013).

Chae Y., Kazemibidokhti K., Ricles J.M., *Adaptive time series compensator for delay
compensation of servo-hydraulic actuator systems for real-time hybrid simulation*, Earthquake
Engng Struct Dyn 42:1697-1715 (2013). The command is a time series of the target
displacement ``x`` and its derivatives,

``u_k = a0 x_k + a1 x'_k + a2 x''_k``,

the derivatives by backward differences at the loop rate. The coefficients are the actuator's
inverse model, identified online by least squares over a moving window from the measured
displacement ``x_m``: the commands ``U`` the compensator sent are fitted by
``U = X_m A``, ``X_m = [x_m, x_m', x_m'']`` (same differences), ``A = (X_m^T X_m)^-1 X_m^T U``,
every ``update_interval_s`` over the last ``window_s``. On a pure delay ``tau`` the fit
gives ``a0 = 1``, ``a1 = tau`` (and ``a2`` about ``tau^2 / 2``, Taylor's series of the
advance). The fit is of the command, not of the desired: with the compensator working the
desired equals ``x_m`` and such a fit would drive ``a1`` to 0.

As the paper does, the identified coefficients are bounded and their change per update is
limited; the bounds here are rths' defaults, not the paper's figures: ``a0`` within
``1 +- a0_bound``, ``0 <= a1 <= a1_max_s``, ``|a2| <= a2_max_s2``, a change of at most
``max_change`` of each range per update. A window with too little motion (RMS of ``x_m``
below ``min_rms_m``) or an ill-conditioned one leaves them as they are. The window is a whole
number of update intervals (``window_s`` rounded to one). They start at ``a0 = 1``,
``a1 = delay_s``, ``a2 = 0``: the design's ``num/den`` is that start filter.

The command path is feedforward (the measurement only adapts the coefficients), so ``ats``
runs under either sampling convention; the adaptation takes the measurement of the previous
step, the same one in process and in the node.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from rths_compensator.design.compensator_design import CompensatorDesign, check_design
from rths_compensator.registry import CompensatorSpec, CompensatorType, DesignContext
from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.params import ParameterError, ParameterSpec, ParameterValue

PARAMETERS = (
    ParameterSpec(
        name='ats.delay_s',
        default=0.018,
        description='The expected delay: the start value of a1 (s).',
        min_value=0.0,
        max_value=0.1,
    ),
    ParameterSpec(
        name='ats.window_s',
        default=2.0,
        description='Moving window the coefficients are fitted over (s).',
        min_value=0.01,
        max_value=60.0,
    ),
    ParameterSpec(
        name='ats.update_interval_s',
        default=0.1,
        description='Time between two updates of the coefficients (s).',
        min_value=0.001,
        max_value=10.0,
    ),
    ParameterSpec(
        name='ats.a0_bound',
        default=0.5,
        description='Bound of a0 about 1: a0 within 1 +- a0_bound.',
        min_value=0.0,
        max_value=0.9,
    ),
    ParameterSpec(
        name='ats.a1_max_s',
        default=0.05,
        description='Upper bound of a1, the delay the compensator may take (s); a1 >= 0.',
        min_value=0.0,
        max_value=0.1,
    ),
    ParameterSpec(
        name='ats.a2_max_s2',
        default=5e-4,
        description='Bound of |a2| (s^2).',
        min_value=0.0,
        max_value=0.01,
    ),
    ParameterSpec(
        name='ats.max_change',
        default=0.05,
        description="Largest change of a coefficient per update, as a part of its bounds' range.",
        min_value=0.0,
        max_value=1.0,
    ),
    ParameterSpec(
        name='ats.min_rms_m',
        default=1e-5,
        description='Least RMS measured displacement over the window for an update (m).',
        min_value=0.0,
        max_value=0.1,
    ),
)

CONDITION_LIMIT = 1e12
"""Largest condition number of the (scaled) normal equations an update is made from."""
SKIPPED_ROWS = 2
"""Rows left out after a start or a warm start: the measured differences need two samples."""


def _values(values: Mapping[str, ParameterValue], name: str) -> float:
    return float(values[f'ats.{name}'])


@dataclass(frozen=True, kw_only=True)
class AtsAdaptation:
    """The ATS law's configuration: start values, window, bounds and rate limits.

    Attributes:
        initial: Start values ``(a0, a1, a2)`` (1, s, s^2).
        window_blocks: Update intervals the moving window spans.
        interval_steps: Loop steps between two updates.
        lower: Lower bounds of ``(a0, a1, a2)``.
        upper: Upper bounds of ``(a0, a1, a2)``.
        max_change: Largest change of each coefficient per update.
        min_rms_m: Least RMS measured displacement over the window for an update.

    """

    initial: tuple[float, float, float]
    window_blocks: int
    interval_steps: int
    lower: tuple[float, float, float]
    upper: tuple[float, float, float]
    max_change: tuple[float, float, float]
    min_rms_m: float

    def start(self, rate_hz: float) -> AtsLaw:
        """A law at rest with the start coefficients."""
        return AtsLaw(self, rate_hz)


class AtsLaw:
    """The running ATS compensator: the command and the windowed least-squares fit.

    Per step it adds one row (the previous command against the previous measurement and its
    differences) to the normal equations of the current update interval, in place: nine
    products, no array made. Every ``interval_steps`` the interval's sums join a ring of
    ``window_blocks`` of them (the window's equations are their sum: no subtraction, no
    drift), and the 3x3 system is solved (Jacobi-scaled), bounded and rate-limited.
    """

    def __init__(self, config: AtsAdaptation, rate_hz: float) -> None:
        self.config = config
        self._fs = float(rate_hz)
        self._fs2 = self._fs * self._fs
        self._blocks = np.zeros((max(1, config.window_blocks), 10))
        self._lower = np.asarray(config.lower, dtype=float)
        self._upper = np.asarray(config.upper, dtype=float)
        self._change = np.asarray(config.max_change, dtype=float)
        self.updates = 0
        """Updates made (a window that was refused is not counted)."""
        self.reset()

    @property
    def coefficients(self) -> tuple[float, float, float]:
        """``(a0, a1, a2)`` now."""
        return (self._a0, self._a1, self._a2)

    def reset(self) -> None:
        """Return to rest, with the start coefficients and an empty window."""
        self._a0, self._a1, self._a2 = self.config.initial
        self._x1 = self._x2 = 0.0  # desired of steps k-1, k-2
        self._m1 = self._m2 = 0.0  # measurements before the one given now
        self._u1 = 0.0  # the previous command
        self._sums = [0.0] * 10
        self._count = 0
        self._skip = SKIPPED_ROWS
        self._blocks[:] = 0.0
        self._head = 0
        self.updates = 0

    def prime(self, history: FloatArray) -> None:
        """Start coefficients, the desired differences of ``history``'s end, no rows yet."""
        self.reset()
        xs = np.asarray(history, dtype=float).reshape(-1)
        if xs.size >= 1:
            self._x1 = float(xs[-1])
        if xs.size >= 2:
            self._x2 = float(xs[-2])

    def step(self, desired: float, measured: float) -> float:
        """Add the row of ``measured`` (previous step's), update if due; the command."""
        fs, fs2 = self._fs, self._fs2
        m1 = self._m1
        mv = (measured - m1) * fs
        ma = (measured - 2.0 * m1 + self._m2) * fs2
        self._m2, self._m1 = m1, measured
        if self._skip:
            self._skip -= 1
        else:
            u, s = self._u1, self._sums
            s[0] += measured * measured
            s[1] += measured * mv
            s[2] += measured * ma
            s[3] += mv * mv
            s[4] += mv * ma
            s[5] += ma * ma
            s[6] += measured * u
            s[7] += mv * u
            s[8] += ma * u
            s[9] += 1.0
        self._count += 1
        if self._count >= self.config.interval_steps:
            self._update()
        x1 = self._x1
        v = (desired - x1) * fs
        a = (desired - 2.0 * x1 + self._x2) * fs2
        command = self._a0 * desired + self._a1 * v + self._a2 * a
        self._x2, self._x1 = x1, desired
        self._u1 = command
        return command

    def _update(self) -> None:
        """Close the interval's sums into the window and refit the coefficients."""
        self._blocks[self._head] = self._sums
        self._head = (self._head + 1) % self._blocks.shape[0]
        self._sums = [0.0] * 10
        self._count = 0
        t = self._blocks.sum(axis=0)
        rows = t[9]
        if rows < 3 or t[0] <= rows * self.config.min_rms_m**2:
            return
        normal = np.array([[t[0], t[1], t[2]], [t[1], t[3], t[4]], [t[2], t[4], t[5]]])
        scale = np.sqrt(np.diag(normal))
        if not np.all(scale > 0):
            return
        scaled = normal / np.outer(scale, scale)
        if not np.isfinite(scaled).all() or np.linalg.cond(scaled) > CONDITION_LIMIT:
            return
        fit = np.linalg.solve(scaled, t[6:9] / scale) / scale
        if not np.isfinite(fit).all():
            return
        old = np.array(self.coefficients)
        step = np.clip(fit - old, -self._change, self._change)
        new = np.clip(old + step, self._lower, self._upper)
        self._a0, self._a1, self._a2 = (float(c) for c in new)
        self.updates += 1


def adaptation(values: Mapping[str, ParameterValue], rate_hz: float) -> AtsAdaptation:
    """The law's configuration from the type's parameter values at a loop rate."""
    bound = _values(values, 'a0_bound')
    a1_max = _values(values, 'a1_max_s')
    a2_max = _values(values, 'a2_max_s2')
    change = _values(values, 'max_change')
    interval = max(1, round(_values(values, 'update_interval_s') * rate_hz))
    window = max(1, round(_values(values, 'window_s') * rate_hz / interval))
    delay = min(_values(values, 'delay_s'), a1_max)
    return AtsAdaptation(
        initial=(1.0, delay, 0.0),
        window_blocks=window,
        interval_steps=interval,
        lower=(1.0 - bound, 0.0, -a2_max),
        upper=(1.0 + bound, a1_max, a2_max),
        max_change=(change * 2 * bound, change * a1_max, change * 2 * a2_max),
        min_rms_m=_values(values, 'min_rms_m'),
    )


def time_series_taps(coefficients: tuple[float, float, float], rate_hz: float) -> FloatArray:
    """``a0 + a1 (1 - z^-1) f_s + a2 (1 - z^-1)^2 f_s^2`` as taps in powers of ``z^-1``."""
    a0, a1, a2 = coefficients
    fs = float(rate_hz)
    return np.array([a0 + a1 * fs + a2 * fs**2, -a1 * fs - 2 * a2 * fs**2, a2 * fs**2])


def validate(values: Mapping[str, ParameterValue], rate_hz: float) -> None:
    """The update interval fits in the window.

    Raises:
        ParameterError: An update interval longer than the window (named).

    """
    del rate_hz  # both are in seconds
    if 'ats.window_s' not in values or 'ats.update_interval_s' not in values:
        return
    if _values(values, 'update_interval_s') > _values(values, 'window_s'):
        msg = 'ats.update_interval_s: longer than ats.window_s'
        raise ParameterError(msg)


def build(spec: CompensatorSpec, context: DesignContext) -> CompensatorDesign:
    """The start filter and the ATS law (unit DC gain: ``a0 = 1``)."""
    config = adaptation(spec.values, context.rate_hz)
    design = CompensatorDesign(
        type=spec.type,
        rate_hz=context.rate_hz,
        num=time_series_taps(config.initial, context.rate_hz),
        den=np.array([1.0]),
        parameters=dict(spec.values),
        report={
            'adaptation': 'windowed least squares (Chae et al. 2013)',
            'update_steps': config.interval_steps,
            'window_steps': config.interval_steps * config.window_blocks,
        },
        adaptation=config,
    )
    check_design(design, 1.0, 1e-9)
    return design


TYPE = CompensatorType(
    name='ats',
    summary='Adaptive time series: a0 x + a1 dx + a2 ddx, fitted online (Chae et al. 2013).',
    build=build,
    parameters=PARAMETERS,
    validate=validate,
)
