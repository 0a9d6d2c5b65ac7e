"""``rodeac``: robust decentralised adaptive control (Quiroz et al.), the maRTHS lab baseline.

The compensator of the maRTHS benchmark's participant repository (its ``S3_Controller.m``),
one independent loop per actuator. Each loop is an adaptive FIR inverse model of ``n`` taps
(four in the benchmark), ``u_c,k = theta_k^T T_k`` with ``T_k = (x_t,k, ..., x_t,k-n+1)`` the
target's history, whose taps follow a recursive least-squares (RLS) fit of the actuator's
inverse: the filtered command from the filtered measurement,

``e_k = u~_k - theta_{k-1}^T phi_k``, ``g_k = P_{k-1} phi_k / (lambda + phi_k^T P_{k-1} phi_k)``,
``P_k = (P_{k-1} - g_k phi_k^T P_{k-1}) / lambda``, ``theta_k = theta_{k-1} + g_k e_k``,

``phi_k = (m~_k, ..., m~_k-n+1)``, ``m~`` the measurement and ``u~`` the command, each through
the same Butterworth low-pass (order 4, 20 Hz in the benchmark, ``scipy.signal.butter``).
The command enters its own regression through the filter's direct term ``b0``: the benchmark's
Simulink model solves that algebraic loop iteratively; it is linear, so here it is solved in
closed form,

``u_c,k = (theta_{k-1}^T T_k + g_k^T T_k (s_k - theta_{k-1}^T phi_k)) / (1 - b0 g_k^T T_k)``,

``s_k`` the filter's output before this step's input. The measurement given with step ``k``
is the last one, that of the previous step's command, as in the benchmark.

The start taps ``theta_0`` and covariance ``P_0`` are the offline calibration's (the
benchmark's ``Offline_calibration.m``): with the command equal to the target, the least-squares
fit ``theta_0 = (Gamma^T Gamma)^-1 Gamma^T x_t`` of the target on rows of the measurement's
history, and ``P_0 = (Gamma^T Gamma)^-1``. The benchmark fits in metres and runs in
millimetres, which makes its ``P_0`` a million times the fit's: ``covariance_scale``. Here the
calibration is made on the identified model (the registered type), or on the maRTHS plant
(:mod:`rths_substructure.studies.marths`), or given (the benchmark's own values).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from rths_compensator.design.compensator_design import CompensatorDesign, CompensatorError
from rths_compensator.registry import CompensatorSpec, CompensatorType, DesignContext
from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.params import ParameterError, ParameterSpec, ParameterValue

N_TAPS = ParameterSpec(
    name='rodeac.n_taps',
    default=4,
    description="Taps of the adaptive inverse FIR (the benchmark's 4).",
    min_value=1,
    max_value=64,
)
FORGETTING = ParameterSpec(
    name='rodeac.forgetting',
    default=1.0,
    description="RLS forgetting factor lambda (the benchmark's 1: none).",
    min_value=0.9,
    max_value=1.0,
)
FILTER_HZ = ParameterSpec(
    name='rodeac.filter_hz',
    default=20.0,
    description='Cut-off of the Butterworth low-pass on the measurement and the command (Hz).',
    min_value=0.1,
    max_value=1e4,
)
FILTER_ORDER = ParameterSpec(
    name='rodeac.filter_order',
    default=4,
    description='Order of that Butterworth low-pass.',
    min_value=1,
    max_value=8,
)
COVARIANCE_SCALE = ParameterSpec(
    name='rodeac.covariance_scale',
    default=1e6,
    description=(
        "P_0 over the calibration's (Gamma^T Gamma)^-1: the benchmark's 1e6 (fitted in m, run "
        'in mm).'
    ),
    min_value=1e-6,
    max_value=1e12,
)
CALIBRATION_S = ParameterSpec(
    name='rodeac.calibration_s',
    default=20.0,
    description='Length of the calibration on the model: band-limited white noise (s).',
    min_value=1.0,
    max_value=600.0,
)
CALIBRATION_HZ = ParameterSpec(
    name='rodeac.calibration_hz',
    default=20.0,
    description="Band of the calibration's white noise, 0 to this (Hz).",
    min_value=0.1,
    max_value=1e4,
)
PARAMETERS = (N_TAPS, FORGETTING, FILTER_HZ, FILTER_ORDER, COVARIANCE_SCALE, CALIBRATION_S,
              CALIBRATION_HZ)  # fmt: skip

CALIBRATION_PEAK = 0.01
"""Peak of the calibration's white noise on the model (m): the model is linear, so the taps do
not depend on it, and ``P_0`` is scaled as a test's motion of about a centimetre."""
CALIBRATION_SEED = 20240
"""Seed of the calibration's white noise."""


def butterworth(order: int, cutoff_hz: float, rate_hz: float) -> tuple[FloatArray, FloatArray]:
    """The benchmark's filter, ``butter(order, fc / (fs / 2))`` (bilinear): ``(b, a)``.

    Raises:
        CompensatorError: A cut-off at or above Nyquist.

    """
    from scipy.signal import butter

    if not 0 < cutoff_hz < rate_hz / 2:
        msg = f'rodeac.filter_hz: {cutoff_hz:g} Hz must be below Nyquist ({rate_hz / 2:g} Hz)'
        raise CompensatorError(msg)
    b, a = butter(order, cutoff_hz / (rate_hz / 2))
    return np.asarray(b, dtype=float), np.asarray(a, dtype=float)


def calibrate(
    pairs: list[tuple[FloatArray, FloatArray]], *, n_taps: int, covariance_scale: float
) -> tuple[FloatArray, FloatArray]:
    """``(theta_0, P_0)``: the mean of each record's least-squares fit (command = target).

    Each pair is ``(target, measured)`` of one calibration run; its rows are the measurement's
    history ``(x_m,i, ..., x_m,i-n+1)`` for ``i = n-1 ... N-1`` against ``x_t,i``.

    Raises:
        CompensatorError: No pair, or a record too short or without motion to fit.

    """
    if not pairs:
        msg = 'rodeac: no calibration record'
        raise CompensatorError(msg)
    thetas, covariances = [], []
    for target, measured in pairs:
        x_t = np.asarray(target, dtype=float)
        x_m = np.asarray(measured, dtype=float)
        if x_t.size != x_m.size or x_t.size < 4 * n_taps:
            msg = f'rodeac: a calibration record of {x_t.size} samples is too short to fit'
            raise CompensatorError(msg)
        rows = np.lib.stride_tricks.sliding_window_view(x_m, n_taps)[:, ::-1]
        normal = rows.T @ rows
        if not np.all(np.isfinite(normal)) or np.linalg.cond(normal) > 1e14:
            msg = 'rodeac: a calibration record has too little motion to fit the taps'
            raise CompensatorError(msg)
        inverse = np.linalg.inv(normal)
        thetas.append(inverse @ (rows.T @ x_t[n_taps - 1 :]))
        covariances.append(inverse)
    return np.mean(thetas, axis=0), covariance_scale * np.mean(covariances, axis=0)


@dataclass(frozen=True, kw_only=True)
class RodeacAdaptation:
    """One RoDeAC loop's configuration: start taps and covariance, forgetting, filter.

    Attributes:
        theta0: Start taps, newest first (the calibration's).
        p0: Start covariance ``(n, n)``.
        forgetting: RLS forgetting factor ``lambda`` in ``(0, 1]``.
        b: The low-pass's numerator.
        a: Its denominator, ``a[0] = 1``, of the same length.

    """

    theta0: tuple[float, ...]
    p0: tuple[tuple[float, ...], ...] = field(repr=False)
    forgetting: float = 1.0
    b: tuple[float, ...] = field(repr=False)
    a: tuple[float, ...] = field(repr=False)

    def __post_init__(self) -> None:
        n = len(self.theta0)
        p0 = np.asarray(self.p0, dtype=float)
        if n < 1 or p0.shape != (n, n) or not np.all(np.isfinite(p0)):
            msg = f'rodeac: P_0 must be a finite {n}x{n} matrix, got shape {p0.shape}'
            raise CompensatorError(msg)
        if not np.all(np.isfinite(self.theta0)):
            msg = 'rodeac: theta_0 has non-finite taps'
            raise CompensatorError(msg)
        if not 0 < self.forgetting <= 1:
            msg = f'rodeac.forgetting: must be in (0, 1], got {self.forgetting:g}'
            raise CompensatorError(msg)
        if len(self.a) != len(self.b) or not self.a or self.a[0] != 1.0:
            msg = 'rodeac: the filter needs b and a of one length with a[0] = 1'
            raise CompensatorError(msg)

    def start(self, rate_hz: float) -> RodeacLaw:
        """A loop at rest with the start taps and covariance."""
        del rate_hz  # the filter was designed for the rate
        return RodeacLaw(self)


class _Lowpass:
    """A direct-form II transposed IIR filter on scalars, its output before the input known."""

    def __init__(self, b: tuple[float, ...], a: tuple[float, ...]) -> None:
        self.b = [float(v) for v in b]
        self.a = [float(v) for v in a]
        self.z = [0.0] * (len(b) - 1)

    def free(self) -> float:
        """The output now with a zero input (``y = b0 x`` plus it)."""
        return self.z[0] if self.z else 0.0

    def push(self, x: float) -> float:
        """Take input ``x``; its output."""
        b, a, z = self.b, self.a, self.z
        y = b[0] * x + (z[0] if z else 0.0)
        last = len(z) - 1
        for i in range(last):
            z[i] = b[i + 1] * x + z[i + 1] - a[i + 1] * y
        if z:
            z[last] = b[last + 1] * x - a[last + 1] * y
        return y


class RodeacLaw:
    """One running RoDeAC loop: the adaptive inverse FIR and its RLS update."""

    def __init__(self, config: RodeacAdaptation) -> None:
        self.config = config
        self._n = len(config.theta0)
        self.updates = 0
        """Steps adapted since the start."""
        self.reset()

    @property
    def coefficients(self) -> tuple[float, ...]:
        """The taps ``theta`` now, newest first."""
        return tuple(float(v) for v in self._theta)

    def reset(self) -> None:
        """Return to rest with the start taps and covariance."""
        c = self.config
        self._theta = np.array(c.theta0, dtype=float)
        self._p = np.array(c.p0, dtype=float)
        self._targets = np.zeros(self._n)
        self._phi = np.zeros(self._n)
        self._measured = _Lowpass(c.b, c.a)
        self._command = _Lowpass(c.b, c.a)
        self.updates = 0

    def prime(self, history: FloatArray) -> None:
        """Start taps and covariance, the target history of ``history``'s end, filters at rest."""
        self.reset()
        xs = np.asarray(history, dtype=float).reshape(-1)[-self._n :][::-1]
        self._targets[: xs.size] = xs

    def step(self, desired: float, measured: float) -> float:
        """Adapt on ``measured`` (the last measurement), then the command for ``desired``."""
        targets, phi, theta, p = self._targets, self._phi, self._theta, self._p
        targets[1:] = targets[:-1]
        targets[0] = desired
        phi[1:] = phi[:-1]
        phi[0] = self._measured.push(measured)
        lam = self.config.forgetting
        p_phi = p @ phi
        gain = p_phi / (lam + phi @ p_phi)
        b0 = self._command.b[0]
        g_t = float(gain @ targets)
        prediction = float(theta @ phi)
        denominator = 1.0 - b0 * g_t
        if abs(denominator) < 1e-12:
            msg = 'rodeac: the algebraic loop of the command is singular (1 - b0 g^T T = 0)'
            raise CompensatorError(msg)
        command = (float(theta @ targets) + g_t * (self._command.free() - prediction)) / (
            denominator
        )
        filtered = self._command.push(command)
        theta += gain * (filtered - prediction)
        self._p = (p - np.outer(gain, p_phi)) / lam
        self.updates += 1
        return command


def _white_noise(seconds: float, band_hz: float, rate_hz: float) -> FloatArray:
    """The calibration's input: seeded Gaussian noise cut above ``band_hz``, peak 1 cm."""
    n = max(8, round(seconds * rate_hz))
    spectrum = np.fft.rfft(np.random.default_rng(CALIBRATION_SEED).standard_normal(n))
    spectrum[np.fft.rfftfreq(n, 1.0 / rate_hz) > band_hz] = 0.0
    spectrum[0] = 0.0
    x = np.fft.irfft(spectrum, n)
    return CALIBRATION_PEAK * x / np.max(np.abs(x))


def validate(values: Mapping[str, ParameterValue], rate_hz: float) -> None:
    """The filter's cut-off is below Nyquist.

    Raises:
        ParameterError: A cut-off at or above half the loop rate (named).

    """
    if FILTER_HZ.name in values and float(values[FILTER_HZ.name]) >= rate_hz / 2:
        msg = f'{FILTER_HZ.name}: must be below Nyquist ({rate_hz / 2:g} Hz)'
        raise ParameterError(msg)


def build(spec: CompensatorSpec, context: DesignContext) -> CompensatorDesign:
    """Calibrate on the identified model (command = target: BLWN), then the RoDeAC loop."""
    model = context.model(spec)
    rate = context.rate_hz
    n_taps = int(spec[N_TAPS.name])
    target = _white_noise(float(spec[CALIBRATION_S.name]), float(spec[CALIBRATION_HZ.name]), rate)
    theta0, p0 = calibrate(
        [(target, model.simulate(target))],
        n_taps=n_taps,
        covariance_scale=float(spec[COVARIANCE_SCALE.name]),
    )
    b, a = butterworth(int(spec[FILTER_ORDER.name]), float(spec[FILTER_HZ.name]), rate)
    config = RodeacAdaptation(
        theta0=tuple(float(v) for v in theta0),
        p0=tuple(tuple(float(v) for v in row) for row in p0),
        forgetting=float(spec[FORGETTING.name]),
        b=tuple(float(v) for v in b),
        a=tuple(float(v) for v in a),
    )
    return CompensatorDesign(
        type=spec.type,
        rate_hz=rate,
        num=np.asarray(theta0, dtype=float),
        den=np.array([1.0]),
        parameters=dict(spec.values),
        report={
            'adaptation': 'recursive least squares of the inverse FIR (RoDeAC, Quiroz et al.)',
            'calibration': f'{spec[CALIBRATION_S.name]:g} s of BLWN on the model, command = target',
            'theta0_dc_gain': float(np.sum(theta0)),
        },
        adaptation=config,
    )


TYPE = CompensatorType(
    name='rodeac',
    summary='RoDeAC: an adaptive inverse FIR per actuator, fitted online by RLS (Quiroz et al.).',
    build=build,
    parameters=PARAMETERS,
    needs_model=True,
    validate=validate,
)
