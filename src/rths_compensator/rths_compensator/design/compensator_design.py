"""A compensator design: its transfer function, its checks, its predicted performance, its file.

Every compensator is reduced to its overall discrete transfer function ``G = num/den`` in
powers of ``z^-1`` at the loop rate, and runs as one
:class:`~rths_compensator.runtime.filters.StreamingFilter`. Every design is checked before it
is used or written (:func:`checked_on`): finite coefficients, poles strictly inside the unit
circle, and unit DC gain of the compensated plant within epsilon; a design that fails is
refused with the reason. What the plant model predicts for it (delay, Eq. 17, and RMS error,
Eq. 18, per band; noise and peak gains) goes into its report.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol, cast

import numpy as np
import numpy.typing as npt
import yaml

from rths_compensator.metrics import mean_delay
from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.errors import RthsError
from rths_msgs_py.files import read_mapping
from rths_msgs_py.models.arx import ArxModel

REPORT_BANDS_HZ = (10.0, 20.0, 30.0)
"""Bands ``0..bw`` of the predicted delay and RMS error in a design's report."""
IMPULSE_LENGTH = 1 << 15
"""Samples of the impulse response the noise gain is summed over."""


class CompensatorError(RthsError, ValueError):
    """A compensator that cannot be built; the message says which field and why."""


class AdaptiveLaw(Protocol):
    """The running state of an adaptive compensator: its command, adapted from the measurement.

    The same object runs in process and in the compensator node: :meth:`step` takes this
    step's desired displacement and the last measurement (that of the previous step's command)
    and returns the command.
    """

    @property
    def coefficients(self) -> tuple[float, ...]:
        """The coefficients the command is made with now."""
        ...

    def step(self, desired: float, measured: float) -> float:
        """Adapt from ``measured``, then return the command for ``desired``."""
        ...

    def prime(self, history: FloatArray) -> None:
        """Take the input state it would have after ``history`` (coefficients at the start)."""
        ...

    def reset(self) -> None:
        """Return to rest, with the start coefficients."""
        ...


class Adaptation(Protocol):
    """How an adaptive design's coefficients follow the measurement.

    A frozen, picklable configuration: the node's design worker process sends it with the
    design.
    """

    def start(self, rate_hz: float) -> AdaptiveLaw:
        """A law at rest with the start coefficients, for the loop rate."""
        ...


class FrequencyResponse(Protocol):
    """A plant model a design is checked and predicted on."""

    def frequency_response(self, freqs_hz: npt.ArrayLike) -> npt.NDArray[np.complex128]:
        """The response on the unit circle (or the imaginary axis) at ``freqs_hz``."""
        ...


class RedesignBuilder(Protocol):
    """Makes a compensator's design from its parameter values on a newly identified model.

    A module-level function (the design worker process receives it by reference).
    """

    def __call__(
        self, values: Mapping[str, Any], *, rate_hz: float, model: ArxModel
    ) -> CompensatorDesign:
        """The design of ``values`` at ``rate_hz`` on ``model``."""
        ...


@dataclass(frozen=True, kw_only=True)
class Retuning:
    """How an adaptive FIR follows the plant, and the model its running design was made on.

    Attributes:
        interval_s: Time between two re-identifications.
        window_s: The history each one fits and judges (the last 30 % held out).
        min_improvement: The new model's held-out error must be at most ``1 - min_improvement``
            times the running model's.
        apply_s: From the end of the window to the step the new design takes effect.
        model: The model the running design was made on (the identified file at the start).
        values: The FIR's parameter values, which every redesign keeps.
        updates: Redesigns switched to so far (0: the design from the model file).
        design: Makes the design of ``values`` on a new model (the compensator type's, set
            where the type is built: this record and the runtime import no registry).

    """

    interval_s: float
    window_s: float
    min_improvement: float
    apply_s: float
    model: ArxModel = field(repr=False)
    values: Mapping[str, Any] = field(default_factory=dict, repr=False)
    updates: int = 0
    design: RedesignBuilder = field(repr=False)

    def steps(self, rate_hz: float) -> tuple[int, int, int]:
        """``(interval, window, apply)`` in steps at the loop rate (each at least one)."""
        return (
            max(1, round(self.interval_s * rate_hz)),
            max(1, round(self.window_s * rate_hz)),
            max(1, round(self.apply_s * rate_hz)),
        )


@dataclass(frozen=True, kw_only=True)
class CompensatorDesign:
    """A built compensator: its overall transfer function and a report of its design.

    A feedforward compensator's command is ``u = G(desired)``, ``G = num/den``. With a
    feedback filter ``G_C = feedback_num/feedback_den`` (the vRTHS sample controller's PI) the
    command is ``u = G_C(G(desired) - measured)``, the measurement being the last one the loop
    has (that of the previous step's command, never a later one).
    """

    type: str
    rate_hz: float
    num: FloatArray = field(repr=False)
    den: FloatArray = field(repr=False)
    parameters: dict[str, Any] = field(default_factory=dict)
    report: dict[str, Any] = field(default_factory=dict)
    feedback_num: FloatArray = field(default_factory=lambda: np.zeros(0), repr=False)
    feedback_den: FloatArray = field(default_factory=lambda: np.zeros(0), repr=False)
    adaptation: Adaptation | None = field(default=None, repr=False)
    retuning: Retuning | None = field(default=None, repr=False)

    @property
    def has_feedback(self) -> bool:
        """Whether the command uses the measurement (a feedback filter is set)."""
        return self.feedback_num.size > 0

    @property
    def adaptive(self) -> bool:
        """Whether the coefficients adapt from the measurement (the command is feedforward)."""
        return self.adaptation is not None

    @property
    def needs_measurement(self) -> bool:
        """Whether the running compensator takes the measurement.

        A feedback filter, an adaptive law and the adaptive FIR's re-identification do.
        """
        return self.has_feedback or self.adaptive or self.retuning is not None

    def summary(self) -> dict[str, Any]:
        """A JSON-friendly description for status topics and reports."""
        return {
            'type': self.type,
            'rate_hz': self.rate_hz,
            'num_len': int(self.num.size),
            'den_len': int(self.den.size),
            **({'feedback': True} if self.has_feedback else {}),
            **({'adaptive': True} if self.adaptive else {}),
            **({'retuned': True} if self.retuning is not None else {}),
            **self.parameters,
            **{k: v for k, v in self.report.items() if not isinstance(v, (dict, list))},
        }

    def frequency_response(self, freqs_hz: npt.ArrayLike) -> npt.NDArray[np.complex128]:
        """``G`` on the unit circle."""
        zinv = np.exp(-2j * np.pi * np.asarray(freqs_hz, dtype=float) / self.rate_hz)
        # complex already (numpy's stubs say float); a scalar frequency gives a scalar
        return cast(
            'npt.NDArray[np.complex128]',
            np.polyval(self.num[::-1], zinv) / np.polyval(self.den[::-1], zinv),
        )


def check_design(design: CompensatorDesign, model_dc: float | None, epsilon: float) -> None:
    """Refuse a design with non-finite coefficients, an unstable pole or a DC gain off 1.

    Args:
        design: The design.
        model_dc: DC gain of the plant model it compensates (``None``: no DC check).
        epsilon: Tolerance of the compensated DC gain.

    Raises:
        CompensatorError: The reason.

    """
    for name, values in (('num', design.num), ('den', design.den)):
        if values.size == 0 or not np.all(np.isfinite(values)):
            msg = f'{design.type}: {name} has non-finite coefficients; refused'
            raise CompensatorError(msg)
    if design.den[0] == 0:
        msg = f'{design.type}: leading denominator coefficient is zero; refused'
        raise CompensatorError(msg)
    if design.den.size > 1:
        radius = float(np.max(np.abs(np.roots(design.den))))
        if radius >= 1.0:
            msg = (
                f'{design.type}: unstable compensator (a pole at |z| = {radius:.6g}); a zero of '
                'the model on or outside the unit circle cannot be inverted; refused'
            )
            raise CompensatorError(msg)
    if design.has_feedback:
        _check_feedback(design)
    if model_dc is None:
        return
    dc = model_dc * float(np.sum(design.num) / np.sum(design.den))
    if abs(dc - 1.0) > epsilon * (1 + 1e-6):
        msg = f'{design.type}: the compensated plant has DC gain {dc:.6g}, not 1 +- {epsilon:g}'
        raise CompensatorError(msg)


GAIN_GRID_POINTS = 1 << 14
"""Frequencies from 0 to Nyquist on which a gain limit is checked."""


def peak_gain(design: CompensatorDesign) -> tuple[float, float]:
    """``max |G(f)|`` from 0 to Nyquist and the frequency (Hz) where it is reached."""
    grid = np.linspace(0.0, design.rate_hz / 2, GAIN_GRID_POINTS + 1)
    gain = np.abs(design.frequency_response(grid))
    at = int(np.argmax(gain))
    return float(gain[at]), float(grid[at])


def check_gain_limit(design: CompensatorDesign, limit: float) -> None:
    """Refuse a design whose gain ``|G(f)|`` exceeds ``limit`` anywhere (the node's guard).

    Raises:
        CompensatorError: The peak, where it is, and what would be accepted.

    """
    peak, at_hz = peak_gain(design)
    if peak <= limit:
        return
    bound = ' (or design it with max_gain at most the limit)' if design.type == 'fir' else ''
    msg = (
        f"{design.type}: the compensator's gain reaches {peak:.4g} at {at_hz:.4g} Hz, above "
        f'gain_limit {limit:g}; refused. Lower fc or the taps{bound}, or set gain_limit to '
        f'{suggested_limit(peak)} or more (0: no limit) to run it'
    )
    raise CompensatorError(msg)


IMPROVEMENT_BAND_HZ = REPORT_BANDS_HZ[0]
"""The band ``0..bw`` in which a design must be predicted to track better than none."""


def check_improvement(design: CompensatorDesign) -> None:
    """Refuse a design the model predicts to track worse than no compensation (the node's guard).

    Its RMS error over ``0..IMPROVEMENT_BAND_HZ`` (Eq. 18's expectation, in the design's
    report) is compared with the plant's own; a design without a model's prediction (a design
    file, a gain) passes.

    Raises:
        CompensatorError: Both figures, and what to look at.

    """
    band = f'0_{int(IMPROVEMENT_BAND_HZ)}hz'
    predicted = design.report.get(f'predicted_rms_error_pct_{band}')
    alone = design.report.get(f'uncompensated_rms_error_pct_{band}')
    if not isinstance(predicted, float) or not isinstance(alone, float) or predicted <= alone:
        return
    msg = (
        f'{design.type}: the model predicts an RMS tracking error of {predicted:.3g} % over '
        f'0-{IMPROVEMENT_BAND_HZ:g} Hz, above the {alone:.3g} % of no compensation; refused '
        '(it would drive the specimen further from the test than no compensator): check its '
        'parameters (fc_hz, n_taps) and the model'
    )
    raise CompensatorError(msg)


def suggested_limit(value: float) -> str:
    """``value`` rounded up to two significant figures, for a limit to suggest."""
    exponent = int(np.floor(np.log10(value))) - 1
    return f'{np.ceil(value / 10.0**exponent) * 10.0**exponent:.4g}'


def _check_feedback(design: CompensatorDesign) -> None:
    """A feedback filter: finite, and no pole outside the unit circle (an integrator is fine)."""
    num, den = design.feedback_num, design.feedback_den
    if den.size == 0 or den[0] == 0 or not np.all(np.isfinite(np.r_[num, den])):
        msg = f'{design.type}: the feedback filter has non-finite or no coefficients; refused'
        raise CompensatorError(msg)
    if den.size > 1:
        radius = float(np.max(np.abs(np.roots(den))))
        if radius > 1.0 + 1e-9:
            msg = f'{design.type}: unstable feedback filter (a pole at |z| = {radius:.6g}); refused'
            raise CompensatorError(msg)


def _impulse_response(design: CompensatorDesign, length: int) -> FloatArray:
    """The first ``length`` samples of the design's impulse response.

    An FIR's is its numerator; scipy.signal is imported only for a recursive design, so that a
    node that builds an FIR starts without it.
    """
    if design.den.size == 1:
        return np.r_[design.num / design.den[0], np.zeros(max(0, length - design.num.size))][
            :length
        ]
    from scipy.signal import lfilter

    return np.asarray(lfilter(design.num, design.den, np.r_[1.0, np.zeros(length - 1)]))


def predicted_performance(design: CompensatorDesign, plant_response: Any) -> dict[str, Any]:
    """What the model predicts for the compensated plant: delay and RMS error per band, noise.

    The RMS error is Eq. 18's expectation under white noise band-limited to ``0..bw``: the
    error is ``(T G - 1) x``, so its RMS relative to ``x``'s is the RMS of ``|T G - 1|`` over
    the band (transients and the signal's taper aside).
    """
    f = np.arange(0.0, 31.0)
    t_g = plant_response(f) * design.frequency_response(f)
    impulse = _impulse_response(design, IMPULSE_LENGTH)
    report: dict[str, Any] = {
        f'predicted_delay_ms_0_{int(bw)}hz': 1e3 * mean_delay(f, t_g, (0.0, bw))
        for bw in REPORT_BANDS_HZ
    }
    for bw in REPORT_BANDS_HZ:
        band = np.linspace(0.0, bw, 1 + int(bw * 20))[1:]  # 0.05 Hz apart
        plant = plant_response(band)
        error = plant * design.frequency_response(band) - 1.0
        report[f'predicted_rms_error_pct_0_{int(bw)}hz'] = float(
            100 * np.sqrt(np.mean(np.abs(error) ** 2))
        )
        report[f'uncompensated_rms_error_pct_0_{int(bw)}hz'] = float(
            100 * np.sqrt(np.mean(np.abs(plant - 1.0) ** 2))
        )
    grid = np.linspace(0.0, design.rate_hz / 2, 2049)
    report['noise_gain'] = float(np.sum(impulse**2))
    report['command_noise_per_displacement_noise'] = _feedback_noise_ratio(design, plant_response)
    report['compensator_peak_gain'] = float(np.max(np.abs(design.frequency_response(grid))))
    report['compensated_peak_gain'] = float(
        np.max(np.abs(plant_response(grid) * design.frequency_response(grid)))
    )
    return report


def _feedback_noise_ratio(design: CompensatorDesign, plant_response: Any) -> float:
    """RMS command per RMS of white displacement-sensor noise, in a tracking test.

    0 for a feedforward design (the measurement never reaches its command); for a feedback
    one the closed loop ``u = -G_C / (1 + G_C z^-1 T) n`` over 0..Nyquist on the model (the
    command of step k takes the measurement of step k - 1).
    """
    if not design.has_feedback:
        return 0.0
    f = np.linspace(0.0, design.rate_hz / 2, 4097)[1:]
    zinv = np.exp(-2j * np.pi * f / design.rate_hz)
    g_c = np.polyval(design.feedback_num[::-1], zinv) / np.polyval(design.feedback_den[::-1], zinv)
    closed = g_c / (1.0 + g_c * zinv * plant_response(f))
    return float(np.sqrt(np.mean(np.abs(closed) ** 2)))


def checked_on(
    design: CompensatorDesign, plant: FrequencyResponse, *, epsilon: float, dc_gain: float
) -> CompensatorDesign:
    """``design`` checked against the plant model it compensates, with its prediction.

    Args:
        design: The design (its report may hold the type's own entries already).
        plant: The plant model (an identified ARX model, a Table 3 model).
        epsilon: Tolerance of the compensated DC gain.
        dc_gain: The plant model's DC gain.

    Raises:
        CompensatorError: The design is refused (the reason).

    """
    check_design(design, dc_gain, epsilon)
    report = design.report | predicted_performance(design, plant.frequency_response)
    return replace(design, report=report)


def write_design(path: Path, design: CompensatorDesign) -> None:
    """Write a design file (YAML): type, parameters, rate, num, den (feedback), report."""
    path.parent.mkdir(parents=True, exist_ok=True)
    doc: dict[str, Any] = {
        'type': design.type,
        'rate_hz': design.rate_hz,
        'parameters': design.parameters,
        'num': [float(v) for v in design.num],
        'den': [float(v) for v in design.den],
    }
    if design.has_feedback:
        doc['feedback_num'] = [float(v) for v in design.feedback_num]
        doc['feedback_den'] = [float(v) for v in design.feedback_den]
    doc['report'] = design.report
    path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding='utf-8')


def read_design(
    path: Path, *, rate_hz: float, known_types: Collection[str] | None = None
) -> CompensatorDesign:
    """Read and check a design file.

    Args:
        path: The design file.
        rate_hz: The loop rate it must be designed for.
        known_types: The compensator types of the registry (the caller's: this record
            imports nothing above it); with them, a hand-written file (no ``report``) whose
            ``type`` is none of them nor ``file`` is refused as a mistake. A file rths wrote
            runs whatever made it (a plugin not installed here: the filter is in the file).

    Raises:
        CompensatorError: Missing file, bad field (named), another rate, unstable filter, an
            unknown type in a hand-written file.

    """
    doc = read_mapping(
        path,
        error=CompensatorError,
        missing='design_file: no such file: {path}',
        shape='a mapping with type, rate_hz, num, den',
    )
    try:
        num = np.asarray(doc.get('num'), dtype=float).reshape(-1)
        den = np.asarray(doc.get('den'), dtype=float).reshape(-1)
        rate = float(cast('Any', doc.get('rate_hz')))  # None: the TypeError below
    except (TypeError, ValueError):
        msg = f'{path}: num, den, rate_hz: must be numbers'
        raise CompensatorError(msg) from None
    if abs(rate - rate_hz) > 1e-9 * rate_hz:
        msg = f'{path}: rate_hz: designed for {rate:g} Hz, the loop runs at {rate_hz:g} Hz'
        raise CompensatorError(msg)
    try:
        feedback = {
            name: np.asarray(doc.get(name, []), dtype=float).reshape(-1)
            for name in ('feedback_num', 'feedback_den')
        }
    except (TypeError, ValueError):
        msg = f'{path}: feedback_num, feedback_den: must be numbers'
        raise CompensatorError(msg) from None
    kind = str(doc.get('type', 'file'))
    if known_types is not None and kind not in (*known_types, 'file') and 'report' not in doc:
        msg = (
            f'{path}: type: {kind!r} is not a compensator type (known: '
            f'{", ".join(known_types)}; a filter made elsewhere is type: file)'
        )
        raise CompensatorError(msg)
    design = CompensatorDesign(
        type=kind,
        rate_hz=rate,
        num=num,
        den=den,
        parameters=dict(doc.get('parameters') or {}),
        report=dict(doc.get('report') or {}),
        feedback_num=feedback['feedback_num'],
        feedback_den=feedback['feedback_den'],
    )
    try:
        check_design(design, None, 0.0)
    except CompensatorError as err:
        msg = f'{path}: {err}'
        raise CompensatorError(msg) from None
    return design
