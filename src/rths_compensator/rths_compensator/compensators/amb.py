"""``amb``: adaptive model-based compensation (Chen & Ricles; Fermandois 2019).

After Chen C., Ricles J.M., *Tracking error-based servohydraulic actuator adaptive
compensation for real-time hybrid simulation*, J Struct Eng 136(4):432-440 (2010), and
Fermandois G.A., *Application of model-based compensation methods to real-time hybrid
simulation benchmark*, Struct Control Health Monit 26:e2340 (2019): the command is the
inverse of a third-order actuator model applied to the target displacement ``x``,

``u_k = a0 x_k + a1 x'_k + a2 x''_k + a3 x'''_k``,

the derivatives by backward differences at the loop rate, and the coefficients follow the
gradient of the squared tracking error ``e = x - x_m``. The coefficients are adapted in units
of the expected delay ``tau = delay_s``, ``a_i = c_i tau^i / i!`` (a pure delay ``tau`` is
``c = (1, 1, 1, 1)`` to third order), by a normalised gradient step per loop step,

``c <- c + gain e_{k-1} psi_{k-1-d} / (eps^2 + max(|psi_{k-1-d}|^2, P))``,
``psi = (x, tau x', tau^2 x''/2, tau^3 x'''/6)``,

where the error of step ``k - 1`` (the last measurement's) is matched with the regressor
``d = round(tau f_s)`` steps older, since the command reaches the measurement through the
actuator's delay (the sensitivity of the error to ``c`` is taken as ``psi`` delayed by
``tau``: filtered-x LMS with a pure-delay path model), and ``P`` is the regressor's mean
power over about a second, so that a quiet passage takes no large steps. The coefficients start at
``a0 = 1``, ``a1 = tau``, ``a2 = a3 = 0`` (the design's ``num/den``) and are bounded:
``a0`` in [0.5, 1.5], ``0 <= a1 <= max_delay_s``, ``|a_i| <= max_delay_s^i / i!``.

The command path is feedforward (the measurement only adapts the coefficients).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from rths_compensator.design.compensator_design import CompensatorDesign, check_design
from rths_compensator.registry import CompensatorSpec, CompensatorType, DesignContext
from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.params import ParameterError, ParameterSpec, ParameterValue

DELAY = ParameterSpec(
    name='amb.delay_s',
    default=0.018,
    description='The expected delay: start value of a1, unit of the adaptation (s).',
    min_value=0.001,
    max_value=0.1,
)
GAIN = ParameterSpec(
    name='amb.gain',
    default=0.02,
    description='Step of the normalised gradient adaptation per loop step (0: fixed).',
    min_value=0.0,
    max_value=0.1,
)
MAX_DELAY = ParameterSpec(
    name='amb.max_delay_s',
    default=0.05,
    description='Bounds of the coefficients: 0 <= a1 <= max_delay_s, |a_i| <= max_delay_s^i/i!.',
    min_value=0.001,
    max_value=0.1,
)
NORMALISATION_M = 1e-5
"""``eps`` of the normalisation (m): a regressor much smaller than it adapts slower."""
POWER_TIME_S = 1.0
"""Time constant of the regressor's mean power the step is normalised by (s)."""
A0_BOUNDS = (0.5, 1.5)
"""Bounds of ``a0``."""


@dataclass(frozen=True, kw_only=True)
class AmbAdaptation:
    """The AMB law's configuration.

    Attributes:
        delay_s: The expected delay ``tau`` (s).
        gain: Step of the normalised gradient.
        max_delay_s: The bound of the coefficients (s).

    """

    delay_s: float
    gain: float
    max_delay_s: float

    def start(self, rate_hz: float) -> AmbLaw:
        """A law at rest with the start coefficients."""
        return AmbLaw(self, rate_hz)


class AmbLaw:
    """The running AMB compensator: the command and the gradient step of its coefficients.

    Per step: one error, one dot product over four regressors, four clipped updates; the
    regressors of the last ``d + 2`` steps are kept in a preallocated ring.
    """

    def __init__(self, config: AmbAdaptation, rate_hz: float) -> None:
        self.config = config
        tau = config.delay_s
        self._fs = float(rate_hz)
        self._lag = max(0, round(tau * rate_hz))
        self._ring = np.zeros((self._lag + 2, 4))
        self._smoothing = 1.0 / max(1.0, POWER_TIME_S * rate_hz)
        self._unit = tuple(tau**i / math.factorial(i) for i in range(4))
        ratio = config.max_delay_s / tau
        self._lower = (A0_BOUNDS[0], 0.0, -(ratio**2), -(ratio**3))
        self._upper = (A0_BOUNDS[1], ratio, ratio**2, ratio**3)
        self.reset()

    @property
    def coefficients(self) -> tuple[float, float, float, float]:
        """``(a0, a1, a2, a3)`` now (1, s, s^2, s^3)."""
        c, u = self._c, self._unit
        return (c[0] * u[0], c[1] * u[1], c[2] * u[2], c[3] * u[3])

    def reset(self) -> None:
        """Return to rest, with the start coefficients."""
        self._c = [1.0, 1.0, 0.0, 0.0]
        self._x = [0.0, 0.0, 0.0]  # desired of steps k-1, k-2, k-3
        self._ring[:] = 0.0
        self._k = 0
        self._power = 0.0

    def prime(self, history: FloatArray) -> None:
        """Start coefficients; the desired (and its regressors) of ``history``'s end."""
        self.reset()
        xs = np.asarray(history, dtype=float).reshape(-1)
        for x in xs[-(self._ring.shape[0] + 3) :]:
            self._regressor(float(x))
            self._k += 1

    def _regressor(self, x: float) -> tuple[float, float, float, float]:
        """Psi of this step, stored in the ring and shifted into the desired history."""
        x1, x2, x3 = self._x
        fs = self._fs
        u1, u2, u3 = self._unit[1], self._unit[2], self._unit[3]
        psi = (
            x,
            u1 * (x - x1) * fs,
            u2 * (x - 2.0 * x1 + x2) * fs * fs,
            u3 * (x - 3.0 * x1 + 3.0 * x2 - x3) * fs * fs * fs,
        )
        self._ring[self._k % self._ring.shape[0]] = psi
        self._x = [x, x1, x2]
        return psi

    def step(self, desired: float, measured: float) -> float:
        """Adapt from the previous step's error, then the command for ``desired``."""
        if self._k > self._lag:
            error = self._x[0] - measured
            row = self._ring[(self._k - 1 - self._lag) % self._ring.shape[0]]
            r0, r1, r2, r3 = float(row[0]), float(row[1]), float(row[2]), float(row[3])
            now = r0 * r0 + r1 * r1 + r2 * r2 + r3 * r3
            self._power += self._smoothing * (now - self._power)
            g = self.config.gain * error / (NORMALISATION_M**2 + max(now, self._power))
            c, lo, hi = self._c, self._lower, self._upper
            for i, r in enumerate((r0, r1, r2, r3)):
                c[i] = min(max(c[i] + g * r, lo[i]), hi[i])
        psi = self._regressor(desired)
        self._k += 1
        c = self._c
        return c[0] * psi[0] + c[1] * psi[1] + c[2] * psi[2] + c[3] * psi[3]


def difference_taps(coefficients: tuple[float, ...], rate_hz: float) -> FloatArray:
    """``sum_i a_i ((1 - z^-1) f_s)^i`` as taps in powers of ``z^-1``."""
    taps = np.zeros(len(coefficients))
    for i, a in enumerate(coefficients):
        term = np.array([1.0])
        for _ in range(i):
            term = np.convolve(term, [rate_hz, -rate_hz])
        taps[: term.size] += a * term
    return taps


def validate(values: Mapping[str, ParameterValue], rate_hz: float) -> None:
    """The expected delay is within the bound (at any loop rate).

    Raises:
        ParameterError: A delay above ``max_delay_s`` (named).

    """
    del rate_hz
    delay, bound = values.get(DELAY.name), values.get(MAX_DELAY.name)
    if isinstance(delay, float) and isinstance(bound, float) and delay > bound:
        msg = f'{DELAY.name}: {delay:g} s is above {MAX_DELAY.name} {bound:g} s'
        raise ParameterError(msg)


def build(spec: CompensatorSpec, context: DesignContext) -> CompensatorDesign:
    """The start filter ``1 + tau (1 - z^-1) f_s`` and the AMB law."""
    config = AmbAdaptation(
        delay_s=float(spec[DELAY.name]),
        gain=float(spec[GAIN.name]),
        max_delay_s=float(spec[MAX_DELAY.name]),
    )
    law = config.start(context.rate_hz)
    design = CompensatorDesign(
        type=spec.type,
        rate_hz=context.rate_hz,
        num=difference_taps(law.coefficients, context.rate_hz),
        den=np.array([1.0]),
        parameters=dict(spec.values),
        report={'adaptation': 'normalised gradient of the tracking error (filtered-x)'},
        adaptation=config,
    )
    check_design(design, 1.0, 1e-9)
    return design


TYPE = CompensatorType(
    name='amb',
    summary='Adaptive model-based: a0..a3 on the target and its derivatives, adapted online.',
    build=build,
    parameters=(DELAY, GAIN, MAX_DELAY),
    validate=validate,
)
