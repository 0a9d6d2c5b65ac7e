"""Compensator types, their design from a specification, the design file, the running filter.

Every compensator is reduced to its overall discrete transfer function ``G = num/den`` in
powers of ``z^-1`` at the loop rate, and runs as one
:class:`~rths_compensator.runtime.filters.StreamingFilter`. With the identified plant
``T = B*/A* = B+* B-*/A*`` (Eqs. 2-3) the types are (Table 2 and Eq. 6):

==============  =================================================  ==========================
type            compensator G                                      compensated plant T G
==============  =================================================  ==========================
``none``        1                                                  T
``fir``         A*/B+* . H, H an n-tap FIR (Eqs. 6-14)             B-* H
``npz_ignore``  A* / (B+* B-*(1))                                  B-*/B-*(1)
``zpetc``       A* B- / (B+* B-*(1)^2), B- = z^-q B-*(z)           B-* B- / B-*(1)^2 (q steps)
``zmetc``       A* / (B+* B-)                                      B-*/B- (all-pass)
``model_ff``    alpha^k prod(s - p_i) / prod(s - alpha p_i)        alpha^k K / prod(s - alpha p_i)
``file``        a design file written by ``rths design``           (as designed)
==============  =================================================  ==========================

``model_ff`` is the continuous model-based feedforward compensator on the poles of Model #1
or #2 (Table 3), discretised at the loop rate by ``zoh``, ``tustin`` or ``matched``. Every
design is checked before it is used or written: finite coefficients, poles strictly inside
the unit circle, and unit DC gain of the compensated (model) plant within epsilon; a design
that fails is refused with the reason.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import yaml
from scipy.signal import lfilter

from rths_compensator.design.fir_problem import DEFAULT_EPSILON
from rths_compensator.identification.arx_fit import IdentificationError, read_model
from rths_compensator.runtime.filters import StreamingFilter
from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.errors import RthsError
from rths_msgs_py.files import read_mapping, resolve_path
from rths_msgs_py.models.arx import ArxModel

COMPENSATOR_TYPES: tuple[str, ...] = (
    'none',
    'fir',
    'npz_ignore',
    'zpetc',
    'zmetc',
    'model_ff',
    'file',
)
MODEL_TYPES = ('fir', 'npz_ignore', 'zpetc', 'zmetc')
"""Types designed from an identified discrete model (``model_file``)."""
DISCRETISATIONS = ('zoh', 'tustin', 'matched')
REPORT_BANDS_HZ = (10.0, 20.0, 30.0)
IMPULSE_LENGTH = 1 << 15


class CompensatorError(RthsError, ValueError):
    """A compensator that cannot be built; the message says which field and why."""


@dataclass(frozen=True, kw_only=True)
class CompensatorSpec:
    """What the user asks for (the compensator node's parameters).

    Attributes:
        type: One of :data:`COMPENSATOR_TYPES`.
        model_file: Identified ARX model (``rths identify``) for the discrete types.
        scheme: FIR scheme: ``ls``, ``wls`` or ``mm``.
        n_taps: FIR parameters ``n``.
        fc_hz: FIR cut-off ``f_c``.
        epsilon: Tolerance of Eqs. 12-14 (and of the DC-gain check of every design).
        n_freq: Frequency points ``N`` of the FIR design.
        stopband_bound: Bound on the FIR's ``|T_com|`` above ``f_c`` (0: none).
        alpha: ``model_ff``'s alpha.
        plant_model: ``model_ff``'s plant: ``model1`` or ``model2`` (Table 3).
        discretisation: ``model_ff``'s discretisation: ``zoh``, ``tustin``, ``matched``.
        design_file: A design file (type ``file``).

    """

    type: str = 'none'
    model_file: str = ''
    scheme: str = 'ls'
    n_taps: int = 200
    fc_hz: float = 64.0
    epsilon: float = DEFAULT_EPSILON
    n_freq: int = 1024
    stopband_bound: float = 0.0
    alpha: float = 5.0
    plant_model: str = 'model1'
    discretisation: str = 'tustin'
    design_file: str = ''

    def __post_init__(self) -> None:
        if self.type not in COMPENSATOR_TYPES:
            msg = (
                f'type: unknown compensator type {self.type!r} '
                f'(choose from {", ".join(COMPENSATOR_TYPES)})'
            )
            raise CompensatorError(msg)
        if self.type in MODEL_TYPES and not self.model_file:
            msg = f'model_file: {self.type} is designed from an identified model; give its file'
            raise CompensatorError(msg)
        if self.type == 'file' and not self.design_file:
            msg = 'design_file: required when type is file'
            raise CompensatorError(msg)
        if self.discretisation not in DISCRETISATIONS:
            msg = f'discretisation: must be one of {", ".join(DISCRETISATIONS)}'
            raise CompensatorError(msg)
        if self.alpha <= 1.0:
            msg = f'alpha: must be above 1 (it scales the poles out), got {self.alpha:g}'
            raise CompensatorError(msg)

    def parameters(self) -> dict[str, Any]:
        """The fields that matter for this type (for design files and reports)."""
        keep = {
            'none': (),
            'fir': (
                'model_file',
                'scheme',
                'n_taps',
                'fc_hz',
                'epsilon',
                'n_freq',
                'stopband_bound',
            ),
            'npz_ignore': ('model_file',),
            'zpetc': ('model_file',),
            'zmetc': ('model_file',),
            'model_ff': ('alpha', 'plant_model', 'discretisation'),
            'file': ('design_file',),
        }[self.type]
        return {name: getattr(self, name) for name in keep}


@dataclass(frozen=True, kw_only=True)
class CompensatorDesign:
    """A built compensator: its overall transfer function and a report of its design."""

    type: str
    rate_hz: float
    num: FloatArray = field(repr=False)
    den: FloatArray = field(repr=False)
    parameters: dict[str, Any] = field(default_factory=dict)
    report: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """A JSON-friendly description for status topics and reports."""
        return {
            'type': self.type,
            'rate_hz': self.rate_hz,
            'num_len': int(self.num.size),
            'den_len': int(self.den.size),
            **self.parameters,
            **{k: v for k, v in self.report.items() if not isinstance(v, (dict, list))},
        }

    def frequency_response(self, freqs_hz: npt.ArrayLike) -> npt.NDArray[np.complex128]:
        """``G`` on the unit circle."""
        zinv = np.exp(-2j * np.pi * np.asarray(freqs_hz, dtype=float) / self.rate_hz)
        return np.polyval(self.num[::-1], zinv) / np.polyval(self.den[::-1], zinv)


def _reverse(poly: FloatArray) -> FloatArray:
    """``B-(z^-1) = z^-q B-*(z)``: the coefficients in reverse order (Table 2)."""
    return np.asarray(poly, dtype=float)[::-1].copy()


def _model_ff(spec: CompensatorSpec, rate_hz: float) -> tuple[FloatArray, FloatArray, Any]:
    """``alpha^k prod(s - p_i)/prod(s - alpha p_i)`` discretised (Table 2, first row)."""
    from rths_msgs_py.models.plants import (
        BUILTIN_PLANTS,
        ContinuousPlant,
        discrete_equivalent,
        discretise,
    )

    if spec.plant_model not in BUILTIN_PLANTS:
        msg = f'plant_model: must be one of {", ".join(BUILTIN_PLANTS)}'
        raise CompensatorError(msg)
    plant = BUILTIN_PLANTS[spec.plant_model]
    poles = np.asarray(plant.poles)
    k = poles.size
    a = spec.alpha
    if np.max(np.abs(a * poles)) / (2 * np.pi) >= rate_hz / 2:
        msg = (
            f'alpha: {a:g} puts the compensated poles beyond Nyquist '
            f'({np.max(np.abs(a * poles)) / 2 / np.pi:.0f} Hz at {rate_hz:g} Hz)'
        )
        raise CompensatorError(msg)
    compensator = ContinuousPlant(
        name='model_ff',
        num=tuple(a**k * np.real(np.poly(poles))),
        den=tuple(np.real(np.poly(a * poles))),
    )
    num_d, den_d = discrete_equivalent(compensator, rate_hz=rate_hz, method=spec.discretisation)
    return num_d, den_d, discretise(plant, rate_hz=rate_hz)


def _check(design: CompensatorDesign, model_dc: float | None, epsilon: float) -> None:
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
    if model_dc is None:
        return
    dc = model_dc * float(np.sum(design.num) / np.sum(design.den))
    if abs(dc - 1.0) > epsilon * (1 + 1e-6):
        msg = f'{design.type}: the compensated plant has DC gain {dc:.6g}, not 1 +- {epsilon:g}'
        raise CompensatorError(msg)


def _prediction(design: CompensatorDesign, plant_response: Any) -> dict[str, Any]:
    """What the model predicts for the compensated plant: delay and RMS error per band, noise.

    The RMS error is Eq. 18's expectation under white noise band-limited to ``0..bw``: the
    error is ``(T G - 1) x``, so its RMS relative to ``x``'s is the RMS of ``|T G - 1|`` over
    the band (transients and the signal's taper aside).
    """
    from rths_compensator.metrics import mean_delay

    f = np.arange(0.0, 31.0)
    t_g = plant_response(f) * design.frequency_response(f)
    impulse = lfilter(design.num, design.den, np.r_[1.0, np.zeros(IMPULSE_LENGTH - 1)])
    report: dict[str, Any] = {
        f'predicted_delay_ms_0_{int(bw)}hz': 1e3 * mean_delay(f, t_g, (0.0, bw))
        for bw in REPORT_BANDS_HZ
    }
    for bw in REPORT_BANDS_HZ:
        band = np.linspace(0.0, bw, 1 + int(bw * 20))[1:]  # 0.05 Hz apart
        error = plant_response(band) * design.frequency_response(band) - 1.0
        report[f'predicted_rms_error_pct_0_{int(bw)}hz'] = float(
            100 * np.sqrt(np.mean(np.abs(error) ** 2))
        )
    grid = np.linspace(0.0, design.rate_hz / 2, 2049)
    report['noise_gain'] = float(np.sum(impulse**2))
    report['compensator_peak_gain'] = float(np.max(np.abs(design.frequency_response(grid))))
    report['compensated_peak_gain'] = float(
        np.max(np.abs(plant_response(grid) * design.frequency_response(grid)))
    )
    return report


def _load_model(spec: CompensatorSpec, base_dir: Path | None) -> ArxModel:
    try:
        return read_model(resolve_path(spec.model_file, base_dir))
    except IdentificationError as err:
        msg = f'model_file: {err}'
        raise CompensatorError(msg) from None


def _model_at(spec: CompensatorSpec, rate_hz: float, base_dir: Path | None) -> ArxModel:
    """The identified model ``spec`` names, refused unless it is at the loop rate."""
    model = _load_model(spec, base_dir)
    if abs(model.rate_hz - rate_hz) > 1e-9 * rate_hz:
        msg = f'model_file: the model is at {model.rate_hz:g} Hz, the loop at {rate_hz:g} Hz'
        raise CompensatorError(msg)
    return model


@contextlib.contextmanager
def _fir_refusal() -> Iterator[None]:
    """An FIR problem or solve refused (``DesignError``) as a ``CompensatorError``."""
    from rths_compensator.design.fir_problem import DesignError

    try:
        yield
    except DesignError as err:
        msg = f'fir: {err}'
        raise CompensatorError(msg) from None


def _fir_problem(spec: CompensatorSpec, b_minus: FloatArray, rate_hz: float) -> Any:
    """The FIR design problem (Eqs. 6-14) ``spec`` asks for on ``B-*``."""
    from rths_compensator.design.fir_problem import FirProblem

    return FirProblem(
        b_minus=b_minus,
        rate_hz=rate_hz,
        n_taps=spec.n_taps,
        fc_hz=spec.fc_hz,
        scheme=spec.scheme,
        epsilon=spec.epsilon,
        n_freq=spec.n_freq,
        stopband_bound=spec.stopband_bound or None,
    )


def cross_check_fir(
    spec: CompensatorSpec, *, rate_hz: float, base_dir: Path | None = None
) -> dict[str, dict[str, Any]]:
    """The FIR problem of ``spec`` solved locally with SLSQP, beside the convex design.

    Both formulations, from NPZ-Ignore's start: ``literal`` (the paper's Eqs. 12-14 as norms
    of the passband magnitude and phase errors) and ``pointwise`` (the convex problem's
    constraints). Each entry holds the solver, status, objective, Eq. 12-14 residuals and
    solve time, as the convex design's ``optimisation`` report does.

    Raises:
        CompensatorError: ``spec`` is not an FIR, or its model or problem is refused.

    """
    from rths_compensator.design.fir_problem import design_slsqp

    if spec.type != 'fir':
        msg = f'cross-check: only an FIR design has one, not {spec.type}'
        raise CompensatorError(msg)
    _, b_minus = _model_at(spec, rate_hz, base_dir).split_zeros()
    with _fir_refusal():
        problem = _fir_problem(spec, b_minus, rate_hz)
        return {
            form: design_slsqp(problem, formulation=form).as_dict()
            for form in ('literal', 'pointwise')
        }


def build_design(
    spec: CompensatorSpec, *, rate_hz: float, base_dir: Path | None = None
) -> CompensatorDesign:
    """Build and check the compensator ``spec`` describes, for the loop rate.

    Raises:
        CompensatorError: The design cannot be made (the message says why).

    """
    from rths_compensator.design.fir_problem import design_convex

    params = spec.parameters()
    if spec.type == 'none':
        return CompensatorDesign(
            type='none', rate_hz=rate_hz, num=np.array([1.0]), den=np.array([1.0])
        )
    if spec.type == 'file':
        return read_design(resolve_path(spec.design_file, base_dir), rate_hz=rate_hz)
    if spec.type == 'model_ff':
        num, den, plant = _model_ff(spec, rate_hz)
        design = CompensatorDesign(
            type='model_ff', rate_hz=rate_hz, num=num, den=den, parameters=params
        )
        _check(design, 1.0, spec.epsilon)
        return replace(design, report=_prediction(design, plant.frequency_response))
    model = _model_at(spec, rate_hz, base_dir)
    b_plus, b_minus = model.split_zeros()
    gain_1 = float(np.sum(b_minus))  # B-*(1)
    a_star = model.a
    report: dict[str, Any] = {'unstable_zeros': int(b_minus.size - 1)}
    if spec.type == 'fir':
        with _fir_refusal():
            solution = design_convex(_fir_problem(spec, b_minus, rate_hz))
        num, den = np.convolve(a_star, solution.h), b_plus
        report |= {'optimisation': solution.as_dict(), 'h': [float(v) for v in solution.h]}
    elif spec.type == 'npz_ignore':
        num, den = a_star / gain_1, b_plus
    elif spec.type == 'zpetc':
        num, den = np.convolve(a_star, _reverse(b_minus)) / gain_1**2, b_plus
        report['zpetc_delay_steps'] = int(b_minus.size - 1)
    else:  # zmetc
        num, den = a_star, np.convolve(b_plus, _reverse(b_minus))
    design = CompensatorDesign(
        type=spec.type,
        rate_hz=rate_hz,
        num=np.asarray(num, float),
        den=np.asarray(den, float),
        parameters=params,
    )
    model_dc = float(np.sum(model.b) / np.sum(model.a))
    _check(design, model_dc, spec.epsilon)
    return replace(design, report=report | _prediction(design, model.frequency_response))


def write_design(path: Path, design: CompensatorDesign) -> None:
    """Write a design file (YAML): type, parameters, rate, num, den, report."""
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {
        'type': design.type,
        'rate_hz': design.rate_hz,
        'parameters': design.parameters,
        'num': [float(v) for v in design.num],
        'den': [float(v) for v in design.den],
        'report': design.report,
    }
    path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding='utf-8')


def read_design(path: Path, *, rate_hz: float) -> CompensatorDesign:
    """Read and check a design file.

    Raises:
        CompensatorError: Missing file, bad field (named), another rate, unstable filter.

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
        rate = float(doc.get('rate_hz'))
    except (TypeError, ValueError):
        msg = f'{path}: num, den, rate_hz: must be numbers'
        raise CompensatorError(msg) from None
    if abs(rate - rate_hz) > 1e-9 * rate_hz:
        msg = f'{path}: rate_hz: designed for {rate:g} Hz, the loop runs at {rate_hz:g} Hz'
        raise CompensatorError(msg)
    kind = str(doc.get('type', 'file'))
    design = CompensatorDesign(
        type=kind,
        rate_hz=rate,
        num=num,
        den=den,
        parameters=dict(doc.get('parameters') or {}),
        report=dict(doc.get('report') or {}),
    )
    try:
        _check(design, None, 0.0)
    except CompensatorError as err:
        msg = f'{path}: {err}'
        raise CompensatorError(msg) from None
    return design


class Compensator:
    """A running compensator: a design and the filter state that applies it."""

    def __init__(self, design: CompensatorDesign) -> None:
        self.design = design
        self._filter = StreamingFilter(design.num, design.den)

    def step(self, desired: float) -> float:
        """Return the command for this step's desired displacement."""
        return self._filter.step(desired)

    def filter(self, desired: FloatArray) -> FloatArray:
        """Commands for a whole desired history (continuing the current state)."""
        return self._filter.filter(desired)

    def reset(self) -> None:
        """Return to rest."""
        self._filter.reset()

    def prime(self, history: FloatArray) -> None:
        """Take the state it would have after running on ``history`` (a bumpless start)."""
        self._filter.prime(history)
