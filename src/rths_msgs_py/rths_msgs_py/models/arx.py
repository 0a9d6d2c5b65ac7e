"""The discrete ARX model of the plant (the paper's Eqs. 3-5), for plants and identification.

The model of Eq. 4 with the direct-feedthrough term ``b1 u(t)`` and an optional transport
delay of ``d`` whole steps:

    y(t) + a_1 y(t-1) + ... + a_na y(t-na) = b_1 u(t-d) + ... + b_nb u(t-d-nb+1),

that is ``T(z) = z^-d B*(z^-1) / A*(z^-1)`` (Eq. 5). Identification fits it, the model file
stores it, the actuator simulator runs it as a plant and the compensators invert it. The
zeros of ``B*`` split into ``B* = B+* B-*`` (Eq. 3): ``B+*`` is monic and holds the zeros
strictly inside the unit circle, ``B-*`` the gain and every zero on or outside it (within
:data:`UNIT_CIRCLE_TOLERANCE` of the circle counts as outside, since it cannot be inverted
stably).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import numpy.typing as npt

from rths_msgs_py.arrays import ComplexArray, FloatArray
from rths_msgs_py.errors import RthsError
from rths_msgs_py.models.lti import from_z_inverse

if TYPE_CHECKING:
    import control

UNIT_CIRCLE_TOLERANCE = 1e-6
"""Zeros with ``|z| >= 1 - tolerance`` are treated as unstable (not inverted)."""


class ModelError(RthsError, ValueError):
    """Model coefficients that do not make a model; the message names the field."""


def _coefficients(name: str, values: Any) -> FloatArray:
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        msg = f'{name}: must be a non-empty list of finite coefficients'
        raise ModelError(msg) from None
    if arr.ndim != 1 or arr.size == 0 or not np.all(np.isfinite(arr)):
        msg = f'{name}: must be a non-empty list of finite coefficients'
        raise ModelError(msg)
    return arr


@dataclass(frozen=True, kw_only=True)
class ArxModel:
    """An ARX model ``z^-d B*(z^-1) / A*(z^-1)`` (Eqs. 4-5) at a sample rate.

    It may be unstable (identification fits every order and scores them);
    :meth:`require_stable` refuses an unstable one where it has to run.

    Attributes:
        a: ``[1, a_1, ..., a_na]``.
        b: ``[b_1, ..., b_nb]``; ``b_1`` multiplies ``u(t - d)`` (direct feedthrough).
        rate_hz: The sample rate the model is at.
        delay_steps: ``d``, whole steps of transport delay in front of ``B*``.
        name: Label used in reports.

    """

    a: FloatArray = field(repr=False)
    b: FloatArray = field(repr=False)
    rate_hz: float
    delay_steps: int = 0
    name: str = 'arx'

    def __post_init__(self) -> None:
        a = _coefficients('plant.a', self.a)
        b = _coefficients('plant.b', self.b)
        if a[0] != 1.0:
            msg = f'plant.a: the first coefficient a0 must be 1, got {a[0]!r}'
            raise ModelError(msg)
        if not np.isfinite(self.rate_hz) or self.rate_hz <= 0:
            msg = f'plant.fs: must be a positive rate in Hz, got {self.rate_hz!r}'
            raise ModelError(msg)
        if int(self.delay_steps) != self.delay_steps or self.delay_steps < 0:
            msg = f'plant.delay_steps: must be a whole number >= 0, got {self.delay_steps!r}'
            raise ModelError(msg)
        object.__setattr__(self, 'a', a)
        object.__setattr__(self, 'b', b)
        object.__setattr__(self, 'delay_steps', int(self.delay_steps))

    @property
    def na(self) -> int:
        """Number of poles."""
        return int(self.a.size - 1)

    @property
    def nb(self) -> int:
        """Number of zeros plus one."""
        return int(self.b.size)

    @property
    def poles(self) -> FloatArray | ComplexArray:
        """Poles in z (float64 when every pole is real, as :func:`numpy.roots` gives them)."""
        if not self.na:
            return np.zeros(0, complex)
        return cast('FloatArray | ComplexArray', np.roots(self.a))

    @property
    def zeros(self) -> FloatArray | ComplexArray:
        """Zeros in z, the roots of ``B*`` (float64 when every zero is real)."""
        if self.nb <= 1:
            return np.zeros(0, complex)
        return cast('FloatArray | ComplexArray', np.roots(self.b))

    @property
    def is_stable(self) -> bool:
        """All poles strictly inside the unit circle."""
        return self.na == 0 or bool(np.max(np.abs(self.poles)) < 1.0)

    def require_stable(self) -> ArxModel:
        """Return ``self``, or raise when A has poles on or outside the unit circle."""
        if not self.is_stable:
            msg = 'plant.a: A(z^-1) has poles on or outside the unit circle (unstable)'
            raise ModelError(msg)
        return self

    @property
    def dc_gain(self) -> float:
        """``T(1) = B*(1) / A*(1)``."""
        return float(np.sum(self.b) / np.sum(self.a))

    def split_zeros(
        self, tolerance: float = UNIT_CIRCLE_TOLERANCE
    ) -> tuple[FloatArray, FloatArray]:
        """``(B+*, B-*)`` of Eq. 3 in powers of ``z^-1``: monic stable part, the rest with gain.

        The delay ``z^-d`` is in neither part.
        """
        zeros = self.zeros
        stable = zeros[np.abs(zeros) < 1.0 - tolerance]
        unstable = zeros[np.abs(zeros) >= 1.0 - tolerance]
        b_plus = np.real(np.poly(stable)) if stable.size else np.array([1.0])
        b_minus = self.b[0] * (np.real(np.poly(unstable)) if unstable.size else np.array([1.0]))
        return b_plus, b_minus

    def zero_table(self, *, excited_band_hz: float | None = None) -> list[dict[str, Any]]:
        """Each zero of ``B*``: where it is, whether it is inverted exactly, what data support it.

        A zero's frequency is its angle, ``|arg z| f_s / 2 pi``; ``B+*`` (inverted exactly)
        holds the stable ones, ``B-*`` the rest (approximated by the FIR up to ``fc``, ignored
        or phase-matched by the baselines). ``in_excited_band`` (with ``excited_band_hz``, the
        identification data's upper band edge) says whether the data excite its frequency.
        """
        out = []
        for z in self.zeros:
            row: dict[str, Any] = {
                'zero': [float(z.real), float(z.imag)],
                'magnitude': float(abs(z)),
                'frequency_hz': float(abs(np.angle(z)) * self.rate_hz / (2 * np.pi)),
                'part': 'B+*' if abs(z) < 1.0 - UNIT_CIRCLE_TOLERANCE else 'B-*',
            }
            if excited_band_hz is not None:
                row['in_excited_band'] = bool(row['frequency_hz'] <= excited_band_hz)
            out.append(row)
        return out

    def transfer_function(self) -> tuple[FloatArray, FloatArray]:
        """``(num, den)`` in powers of ``z^-1``, the delay as leading zeros of ``num``."""
        return np.r_[np.zeros(self.delay_steps), self.b], self.a.copy()

    def as_control(self) -> control.TransferFunction:
        """The model as a python-control discrete transfer function (``dt = 1 / rate_hz``)."""
        return from_z_inverse(*self.transfer_function(), 1 / self.rate_hz)

    def frequency_response(self, freqs_hz: npt.ArrayLike) -> ComplexArray:
        """``T(z)`` on the unit circle at ``freqs_hz``."""
        z_inv = np.exp(-2j * np.pi * np.asarray(freqs_hz, dtype=float) / self.rate_hz)
        num = np.polyval(self.b[::-1], z_inv) * z_inv**self.delay_steps
        return num / np.polyval(self.a[::-1], z_inv)

    def simulate(self, u: FloatArray) -> FloatArray:
        """The response to ``u`` from rest."""
        from scipy.signal import lfilter  # here, not at the top: a node starts without it

        shifted = np.r_[np.zeros(self.delay_steps), np.asarray(u, dtype=float)][: np.size(u)]
        return np.asarray(lfilter(self.b, self.a, shifted), dtype=float)

    def as_mapping(self) -> dict[str, Any]:
        """The ``plant:`` section of a plant or model file: ``type: arx``, ``a``, ``b``, ``fs``."""
        doc: dict[str, Any] = {
            'type': 'arx',
            'name': self.name,
            'fs': float(self.rate_hz),
            'a': [float(v) for v in self.a],
            'b': [float(v) for v in self.b],
        }
        if self.delay_steps:
            doc['delay_steps'] = self.delay_steps
        return doc
