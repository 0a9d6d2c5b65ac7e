"""Plant models: from the actuator's command to its measured displacement.

The plant is the actuator coupled to the specimen (the paper's Section 4). Built in are the
paper's continuous models of Table 3 in the form of Eq. 1,

    T(s) = K / prod_i (s - p_i),

with ``K = prod_i (-p_i)``, which gives T(0) = 1 exactly (unit DC gain). The gains printed in
Table 3 (1.155e6 and 3.834e8) are rounded: they would give DC gains of 1.042 and 1.022
(:func:`table3_dc_gain`).

A user plant comes from a YAML file (:mod:`rths_msgs_py.models.plant_files`): a continuous
transfer function (``num``/``den``), zeros-poles-gain, a continuous state-space model, or a
discrete ARX model (``a``, ``b``, ``fs``) of Eq. 4; each with an optional pure transport delay
(``delay_s`` or ``delay_steps``).

The plants offered by name are registered here (:class:`NamedPlant`, :func:`register_plant`;
``model1``, ``model2``, ``ideal``); the plant-file types in
:mod:`~rths_msgs_py.models.plant_files`.

Every plant becomes a :class:`DiscretePlant` at the loop rate. Continuous plants are
discretised exactly by zero-order hold, a fractional delay included (the held command reaches
the plant part-way through an interval). One loop step holds the command ``u_k`` over one
interval and measures at its end, so the discrete plant from ``u_k`` to ``x_k`` has a direct
term, like the paper's ARX model (Eq. 4, term ``b1 u(t)``). When the plant's relative degree
is 2 or more, velocity and acceleration are exact outputs of the discretised model; otherwise
(and for ARX plants) they are backward differences of the displacement.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import numpy.typing as npt

from rths_msgs_py.arrays import ComplexArray, FloatArray
from rths_msgs_py.models.arx import ArxModel, ModelError
from rths_msgs_py.models.lti import state_space_response, z_inverse_coefficients, zero_order_hold
from rths_msgs_py.registry import Registry
from rths_msgs_py.sampling import Sampling, check_sampling

if TYPE_CHECKING:
    import control

DELAY_TOLERANCE_STEPS = 1e-6
"""A delay in seconds on a discrete plant must be this close to a whole number of steps."""


class PlantError(ModelError):
    """A plant that cannot be simulated; the message names the field."""


def finite_vector(name: str, values: Any) -> FloatArray:
    """A plant field as a non-empty vector of finite numbers (``PlantError`` names ``name``)."""
    try:
        arr = np.atleast_1d(np.asarray(values, dtype=float))
    except (TypeError, ValueError):
        msg = f'{name}: expected a list of numbers, got {values!r}'
        raise PlantError(msg) from None
    if arr.ndim != 1 or arr.size == 0:
        msg = f'{name}: expected a non-empty list of numbers'
        raise PlantError(msg)
    if not np.all(np.isfinite(arr)):
        msg = f'{name}: coefficients must be finite'
        raise PlantError(msg)
    return arr


@dataclass(frozen=True, kw_only=True)
class ContinuousPlant:
    """A continuous transfer function ``num(s) / den(s)`` (highest power first).

    Attributes:
        name: Label used in reports.
        num: Numerator coefficients.
        den: Denominator coefficients (degree >= numerator's).

    """

    name: str
    num: tuple[float, ...]
    den: tuple[float, ...]

    def __post_init__(self) -> None:
        num = np.trim_zeros(finite_vector('plant.num', self.num), 'f')
        den = np.trim_zeros(finite_vector('plant.den', self.den), 'f')
        if den.size == 0 or num.size == 0:
            msg = 'plant: numerator and denominator must not be zero'
            raise PlantError(msg)
        if num.size > den.size:
            msg = 'plant.num: improper transfer function (numerator degree above denominator)'
            raise PlantError(msg)
        if den.size > 1 and np.any(np.roots(den).real >= 0):
            msg = f'plant.den: unstable or marginal poles {np.roots(den)}; the plant must be stable'
            raise PlantError(msg)
        object.__setattr__(self, 'num', tuple(float(v) for v in num / den[0]))
        object.__setattr__(self, 'den', tuple(float(v) for v in den / den[0]))

    @classmethod
    def all_pole(
        cls, name: str, poles: tuple[complex, ...], gain: float | None = None
    ) -> ContinuousPlant:
        """``K / prod(s - p_i)`` (Eq. 1); ``gain=None`` gives unit DC gain."""
        p = np.asarray(poles, dtype=complex)
        if not np.allclose(np.sort_complex(p), np.sort_complex(p.conj())):
            msg = f'plant.poles: complex poles must come in conjugate pairs, got {poles}'
            raise PlantError(msg)
        den = np.real(np.poly(p))
        k = den[-1] if gain is None else gain
        return cls(name=name, num=(float(k),), den=tuple(den))

    @classmethod
    def from_zpk(cls, name: str, zeros: Any, poles: Any, gain: float) -> ContinuousPlant:
        """From zeros, poles (rad/s, conjugate pairs) and gain."""
        z = np.asarray(zeros, dtype=complex).reshape(-1)
        p = np.asarray(poles, dtype=complex).reshape(-1)
        for label, roots in (('zeros', z), ('poles', p)):
            if not np.allclose(np.sort_complex(roots), np.sort_complex(roots.conj())):
                msg = f'plant.{label}: complex values must come in conjugate pairs'
                raise PlantError(msg)
        import control

        nums, dens = control.tfdata(control.zpk(z, p, gain))
        return cls(name=name, num=tuple(np.real(nums[0][0])), den=tuple(np.real(dens[0][0])))

    @classmethod
    def from_state_space(cls, name: str, a: Any, b: Any, c: Any, d: Any) -> ContinuousPlant:
        """From a single-input single-output state-space model."""
        try:
            a_m = np.atleast_2d(np.asarray(a, dtype=float))
            b_m = np.asarray(b, dtype=float).reshape(-1, 1)
            c_m = np.asarray(c, dtype=float).reshape(1, -1)
            d_m = np.asarray(d, dtype=float).reshape(1, 1)
        except (TypeError, ValueError):
            msg = 'plant: A, B, C, D must be numeric matrices of one input and one output'
            raise PlantError(msg) from None
        n = a_m.shape[0]
        if a_m.shape != (n, n) or b_m.shape[0] != n or c_m.shape[1] != n:
            msg = f'plant.A: shapes do not fit (A {a_m.shape}, B {b_m.shape}, C {c_m.shape})'
            raise PlantError(msg)
        import control

        nums, dens = control.tfdata(control.ss2tf(a_m, b_m, c_m, d_m))
        num, den = np.asarray(nums[0][0], dtype=float), dens[0][0]
        while num.size > 1 and abs(num[0]) <= 1e-12 * np.max(np.abs(num)):
            num = num[1:]  # ss2tf round-off where the true leading coefficients are zero
        return cls(name=name, num=tuple(num), den=tuple(den))

    @property
    def poles(self) -> FloatArray | ComplexArray:
        """Poles in rad/s (float64 when every pole is real, as :func:`numpy.roots` gives them)."""
        return cast('FloatArray | ComplexArray', np.roots(self.den))

    @property
    def relative_degree(self) -> int:
        """Denominator degree minus numerator degree."""
        return len(self.den) - len(self.num)

    def as_control(self) -> control.TransferFunction:
        """The plant as a python-control transfer function."""
        import control

        return control.tf(self.num, self.den)

    def frequency_response(self, freqs_hz: npt.ArrayLike) -> ComplexArray:
        """``T(j 2 pi f)``."""
        s = 2j * np.pi * np.asarray(freqs_hz, dtype=float)
        # complex already (numpy's stubs say float); a scalar frequency gives a scalar
        return cast('ComplexArray', np.polyval(self.num, s) / np.polyval(self.den, s))


MODEL_1 = ContinuousPlant.all_pole('model1', (-128.06, -32.08 + 87.34j, -32.08 - 87.34j))
"""The paper's Model #1 (Table 3, 3 poles), with unit DC gain."""

MODEL_2 = ContinuousPlant.all_pole(
    'model2', (-119.39 + 186.34j, -119.39 - 186.34j, -37.77 + 78.93j, -37.77 - 78.93j)
)
"""The paper's Model #2 (Table 3, 4 poles), with unit DC gain."""

IDEAL = ContinuousPlant(name='ideal', num=(1.0,), den=(1.0,))
"""A perfect transfer system: the measured displacement is the command (RTHS checks)."""


@dataclass(frozen=True, kw_only=True)
class NamedPlant:
    """A plant offered by name: the simulator's ``plant`` parameter, ``model_ff``'s model.

    Attributes:
        name: The name (``model1``).
        summary: One line for help texts and docs.
        model: The continuous model.
        model_based: Compensators may be designed on it (its poles: ``model_ff``'s
            ``plant_model``; the sweep's true plant). ``False`` for ``ideal``.

    """

    name: str
    summary: str
    model: ContinuousPlant
    model_based: bool = True


_NAMED: Registry[NamedPlant] = Registry(
    what='plant',
    field='plant',
    name_of=lambda plant: plant.name,
    error=PlantError,
    reserved=lambda name: name == 'file',  # the plant-file choice
)


def register_plant(plant: NamedPlant) -> NamedPlant:
    """Offer a plant by name; returns it.

    Raises:
        PlantError: The name is taken (or is ``file``, the plant-file choice).

    """
    return _NAMED.register(plant)


def unregister_plant(name: str) -> NamedPlant:
    """Remove a named plant (tests and interactive sessions); returns it.

    Raises:
        PlantError: No such plant.

    """
    return _NAMED.unregister(name)


def named_plant(name: str) -> NamedPlant:
    """The plant registered as ``name``.

    Raises:
        PlantError: No such plant (the message lists the registered ones).

    """
    return _NAMED.get(name)


def plant_names(*, model_based: bool = False) -> tuple[str, ...]:
    """The registered plant names (only those compensators may be designed on, if asked)."""
    return tuple(p.name for p in _NAMED if p.model_based or not model_based)


TABLE3_GAINS: dict[str, float] = {'model1': 1.155e6, 'model2': 3.834e8}


def table3_dc_gain(name: str) -> float:
    """DC gain the rounded Table 3 gain would give, ``K_table / prod(-p_i)``."""
    return TABLE3_GAINS[name] / named_plant(name).model.den[-1]


@dataclass(frozen=True, kw_only=True)
class DiscretePlant:
    """The plant at the loop rate in state-space form, with an integer command delay.

    ``v_k = u_{k - delay_steps}``; ``x_{k+1} = A x_k + B v_k``; ``y_k = C x_k + D v_k``. The
    rows of ``y`` are the displacement and, when ``exact_derivatives``, velocity and
    acceleration; a physical model of the transfer system with its specimen has a fourth row,
    the force the actuator applies (``measures_force``).

    Attributes:
        name: Label.
        rate_hz: Loop rate.
        a: State matrix ``(n, n)``.
        b: Input vector ``(n,)``.
        c: Output matrix ``(1 or 3, n)``.
        d: Direct terms ``(1 or 3,)``.
        delay_steps: Whole steps of transport delay in front of the model.

    """

    name: str
    rate_hz: float
    a: FloatArray = field(repr=False)
    b: FloatArray = field(repr=False)
    c: FloatArray = field(repr=False)
    d: FloatArray = field(repr=False)
    delay_steps: int = 0

    @property
    def order(self) -> int:
        """Number of states."""
        return int(self.a.shape[0])

    @property
    def exact_derivatives(self) -> bool:
        """Whether velocity and acceleration are outputs of the model."""
        return self.c.shape[0] >= 3

    @property
    def measures_force(self) -> bool:
        """Whether the applied force is an output of the model (a physical plant)."""
        return self.c.shape[0] == 4

    def as_control(self) -> control.StateSpace:
        """Command to displacement as a python-control system (``dt = 1 / rate_hz``), no delay."""
        import control

        b = self.b.reshape(-1, 1)
        return control.ss(self.a, b, self.c[:1], self.d[:1].reshape(1, 1), 1 / self.rate_hz)

    def transfer_function(self) -> tuple[FloatArray, FloatArray]:
        """Command-to-displacement ``(num, den)`` in powers of ``z^-1``, delay included."""
        num, den = z_inverse_coefficients(self.as_control())
        while num.size > 1 and abs(num[-1]) <= 1e-12 * np.max(np.abs(num)):
            num = num[:-1]  # round-off left where the true coefficient is zero
        return np.r_[np.zeros(self.delay_steps), num], den

    def frequency_response(self, freqs_hz: npt.ArrayLike) -> ComplexArray:
        """Command-to-displacement response at ``freqs_hz``."""
        f = np.asarray(freqs_hz, dtype=float)
        z = np.exp(2j * np.pi * f / self.rate_hz)
        response = state_space_response(self.a, self.b, self.c[:1], self.d[:1], z)
        return response.reshape(f.shape) * z ** (-self.delay_steps)

    def as_arx(self) -> ArxModel:
        """The exact command-to-displacement model as an ARX model (a model file's form)."""
        num, den = self.transfer_function()
        delay = int(np.argmax(np.abs(num) > 0))
        return ArxModel(
            a=den / den[0], b=num[delay:] / den[0], rate_hz=self.rate_hz, delay_steps=delay
        )

    def as_sampled(self, sampling: Sampling) -> DiscretePlant:
        """The plant from command ``k`` to the measurement of step ``k`` under ``sampling``.

        The state-space form measures at the end of the hold; under ``tick`` the measurement of
        step ``k`` responds to commands up to ``k - 1``: one more step of delay.
        """
        extra = 1 if check_sampling(sampling) == 'tick' else 0
        return replace(self, delay_steps=self.delay_steps + extra)


def _phase_variable_realisation(
    plant: ContinuousPlant,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """States ``w^(i) / s^i`` of ``w = u / den(s)``; outputs ``y, y', y''`` where proper.

    ``s`` is the geometric mean of the pole magnitudes, which keeps the matrices well
    conditioned. Returns ``(A, B, C, D)`` with 3 output rows when the relative degree is at
    least 2, else 1.
    """
    den = np.asarray(plant.den)
    num = np.asarray(plant.num)
    n = den.size - 1
    if n == 0:  # a static gain
        return np.zeros((0, 0)), np.zeros(0), np.zeros((1, 0)), np.array([num[0] / den[0]])
    scale = float(np.exp(np.mean(np.log(np.abs(plant.poles)))))
    d_low = den[::-1][:n]  # d_i: coefficient of s^i, i < n (monic)
    a = np.zeros((n, n))
    a[: n - 1, 1:] = np.eye(n - 1) * scale
    a[n - 1, :] = -d_low * scale ** np.arange(n) / scale ** (n - 1)
    b = np.zeros(n)
    b[n - 1] = 1.0 / scale ** (n - 1)
    orders = 3 if plant.relative_degree >= 2 else 1
    c = np.zeros((orders, n))
    d = np.zeros(orders)
    g0 = num[::-1]  # coefficient of w^(j) in y
    for q in range(orders):
        g = np.zeros(n + 1)
        g[q : q + g0.size] = g0  # y^(q) = sum_j num_j w^(j + q)
        c[q] = g[:n] * scale ** np.arange(n) + g[n] * (-d_low * scale ** np.arange(n))
        d[q] = g[n]
    return a, b, c, d


def discretise(plant: ContinuousPlant, *, rate_hz: float, delay_s: float = 0.0) -> DiscretePlant:
    """Exact zero-order-hold discretisation, with a transport delay of any length.

    With ``delay = m h + delta`` (``0 <= delta < h``), the held command reaches the plant
    ``delta`` into an interval: ``x_{k+1} = Phi x_k + G0 v_k + G1 v_{k-1}`` with
    ``G0 = int_0^{h-delta} e^{As} ds B`` and ``G1 = e^{A(h-delta)} int_0^delta e^{As} ds B``,
    ``v_k = u_{k-m}``. The output is taken at the end of the interval.
    """
    if not np.isfinite(rate_hz) or rate_hz <= 0:
        msg = f'loop_rate_hz: must be positive, got {rate_hz!r}'
        raise PlantError(msg)
    if not np.isfinite(delay_s) or delay_s < 0:
        msg = f'plant.delay_s: must be >= 0, got {delay_s!r}'
        raise PlantError(msg)
    h = 1.0 / rate_hz
    steps = int(np.floor(delay_s / h + DELAY_TOLERANCE_STEPS))
    delta = max(delay_s - steps * h, 0.0)
    if delta < DELAY_TOLERANCE_STEPS * h:
        delta = 0.0
    a_c, b_c, c_c, d_c = _phase_variable_realisation(plant)
    n = a_c.shape[0]
    if n == 0:
        return DiscretePlant(
            name=plant.name,
            rate_hz=rate_hz,
            a=np.zeros((0, 0)),
            b=np.zeros(0),
            c=np.zeros((1, 0)),
            d=d_c,
            delay_steps=steps,
        )

    # By hand: python-control's sample_system has no fractional input delay and keeps C, D
    # (here the output is read at the end of the interval).
    def hold(t: float) -> tuple[FloatArray, FloatArray]:
        return zero_order_hold(a_c, b_c, t)

    phi, g_full = hold(h)
    if delta == 0.0:
        a, b = phi, g_full
        c, d = c_c @ phi, c_c @ g_full + d_c
    else:
        phi_rest, g0 = hold(h - delta)
        _, g_delta = hold(delta)
        g1 = phi_rest @ g_delta
        a = np.zeros((n + 1, n + 1))
        a[:n, :n] = phi
        a[:n, n] = g1
        b = np.r_[g0, 1.0]
        c = np.hstack([c_c @ phi, (c_c @ g1)[:, None]])
        d = c_c @ g0 + d_c
    return DiscretePlant(name=plant.name, rate_hz=rate_hz, a=a, b=b, c=c, d=d, delay_steps=steps)


def discrete_equivalent(
    plant: ContinuousPlant, *, rate_hz: float, method: str = 'zoh'
) -> tuple[FloatArray, FloatArray]:
    """A continuous filter as a digital one, ``(num, den)`` in powers of ``z^-1``.

    ``zoh`` is the standard zero-order-hold equivalent (``y_k = C x_k + D u_k``) and
    ``tustin`` the bilinear transform, both from the well-scaled realisation of
    :func:`discretise` (the polynomial coefficients of fast poles span many decades, and a
    transfer-function route loses the low-frequency response); ``matched`` maps poles and zeros
    by ``z = e^{sh}`` and matches the DC gain.
    """
    h = 1.0 / rate_hz
    # matched by hand: python-control's leaves the zeros at infinity there, this puts them at 0.
    if method == 'matched':
        num = (
            np.real(np.poly(np.exp(np.roots(plant.num) * h)))
            if len(plant.num) > 1
            else (np.ones(1))
        )
        den = np.real(np.poly(np.exp(plant.poles * h)))
        dc = float(np.real(plant.frequency_response([0.0])[0]))
        num = np.pad(num, (0, den.size - num.size)) if num.size < den.size else num
        return num * dc * np.sum(den) / np.sum(num), den
    a_c, b_c, c_c, d_c = _phase_variable_realisation(plant)
    if method not in ('zoh', 'tustin'):
        msg = f'discretisation: must be zoh, tustin or matched, got {method!r}'
        raise PlantError(msg)
    import control

    continuous = control.ss(a_c, b_c.reshape(-1, 1), c_c[:1], d_c[:1].reshape(1, 1))
    return z_inverse_coefficients(control.sample_system(continuous, h, method=method))


def arx_to_discrete(model: ArxModel, *, rate_hz: float, delay_s: float = 0.0) -> DiscretePlant:
    """An ARX plant at the loop rate, ``delay_s`` added to its own delay.

    Refused if the model is unstable or was identified at another rate.
    """
    try:
        model.require_stable()
    except ModelError as err:
        raise PlantError(str(err)) from None
    if abs(model.rate_hz - rate_hz) > 1e-9 * rate_hz:
        msg = (
            f'plant.fs: the ARX model is at {model.rate_hz:g} Hz and cannot run in a '
            f'{rate_hz:g} Hz loop'
        )
        raise PlantError(msg)
    steps_f = delay_s * rate_hz
    if abs(steps_f - round(steps_f)) > DELAY_TOLERANCE_STEPS:
        msg = f'plant.delay_s: {delay_s:g} s is not a whole number of {rate_hz:g} Hz steps'
        raise PlantError(msg)
    from scipy.signal import tf2ss  # here, not at the top: a node starts without it

    size = max(model.a.size, model.b.size)
    # scipy's controllable canonical form: its round-off is lfilter's (python-control's tf2ss
    # may choose another realisation, through slycot where it is installed).
    am, bm, cm, dm = tf2ss(
        np.pad(model.b, (0, size - model.b.size)), np.pad(model.a, (0, size - model.a.size))
    )
    return DiscretePlant(
        name=model.name,
        rate_hz=rate_hz,
        a=np.asarray(am, dtype=float).reshape(size - 1, size - 1),
        b=np.asarray(bm, dtype=float).reshape(-1),
        c=np.asarray(cm, dtype=float).reshape(1, -1),
        d=np.asarray(dm, dtype=float).reshape(-1),
        delay_steps=round(steps_f) + model.delay_steps,
    )


for _plant in (
    NamedPlant(name='model1', summary="the paper's Model #1 (Table 3, 3 poles)", model=MODEL_1),
    NamedPlant(name='model2', summary="the paper's Model #2 (Table 3, 4 poles)", model=MODEL_2),
    NamedPlant(
        name='ideal', summary='measured = commanded (RTHS checks)', model=IDEAL, model_based=False
    ),
):
    register_plant(_plant)
