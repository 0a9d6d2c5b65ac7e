"""Simulated actuator and specimen: the plant from command to measured displacement and force.

The plant is the actuator coupled to the specimen, as identified in the paper's Section 4: a
continuous all-pole transfer function (Eq. 1)

    T(s) = K / prod_i (s - p_i),

from the command to the measured displacement. The built-in models are the paper's Table 3.
Their gain here is ``K = prod_i (-p_i)``, which gives T(0) = 1 exactly (unit DC gain): the
gains printed in Table 3 (1.155e6 and 3.834e8) are rounded and give DC gains of 1.042 and
1.022 (see :func:`table3_dc_gain`).

The plant is discretised exactly by zero-order hold at the loop rate. One step of
:meth:`ActuatorSimulator.step` holds the command ``u_k`` over one sample interval and returns
the state at the end of it: the measured displacement ``x_k``, velocity and acceleration, and
the specimen's restoring force ``f_k = k x + c v + m a`` (mass, damping and stiffness of the
spring-mass specimen). So the discrete plant from ``u_k`` to ``x_k`` has a direct term, as the
paper's ARX model (Eq. 4, term ``b1 u(t)``), and the loop adds no step of latency.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from math import prod

import numpy as np
import numpy.typing as npt
from scipy.signal import cont2discrete, ss2tf

FloatArray = npt.NDArray[np.float64]


class PlantError(ValueError):
    """A plant or specimen is not usable (unstable, non-finite, wrong shape)."""


@dataclass(frozen=True, kw_only=True)
class ContinuousPlant:
    """An all-pole continuous plant ``K / prod(s - p_i)`` (Eq. 1).

    Attributes:
        name: Label used in reports.
        poles: Poles in rad/s; complex poles come in conjugate pairs.
        gain: ``K``; ``None`` gives unit DC gain, ``K = prod(-p_i)``.

    """

    name: str
    poles: tuple[complex, ...]
    gain: float | None = None

    def __post_init__(self) -> None:
        poles = np.asarray(self.poles, dtype=complex)
        if poles.size == 0 or not np.all(np.isfinite(poles)):
            msg = f'plant {self.name!r}: poles must be a non-empty list of finite numbers'
            raise PlantError(msg)
        if np.any(poles.real >= 0):
            msg = f'plant {self.name!r}: every pole needs a negative real part, got {self.poles}'
            raise PlantError(msg)
        if not np.allclose(np.sort_complex(poles), np.sort_complex(poles.conj())):
            msg = f'plant {self.name!r}: complex poles must come in conjugate pairs'
            raise PlantError(msg)

    @property
    def order(self) -> int:
        """Number of poles ``k``."""
        return len(self.poles)

    @property
    def k_gain(self) -> float:
        """The gain ``K`` in use."""
        if self.gain is not None:
            return float(self.gain)
        return float(np.real(prod(-complex(p) for p in self.poles)))

    def denominator(self) -> FloatArray:
        """Coefficients of ``prod(s - p_i)``, highest power first."""
        return np.real(np.poly(np.asarray(self.poles, dtype=complex)))

    def frequency_response(self, freqs_hz: npt.ArrayLike) -> npt.NDArray[np.complex128]:
        """``T(j 2 pi f)`` at the given frequencies."""
        s = 2j * np.pi * np.asarray(freqs_hz, dtype=float)
        return self.k_gain / np.polyval(self.denominator(), s)


MODEL_1 = ContinuousPlant(name='model1', poles=(-128.06, -32.08 + 87.34j, -32.08 - 87.34j))
"""The paper's Model #1 (Table 3, 3 poles), with unit DC gain."""

MODEL_2 = ContinuousPlant(
    name='model2',
    poles=(-119.39 + 186.34j, -119.39 - 186.34j, -37.77 + 78.93j, -37.77 - 78.93j),
)
"""The paper's Model #2 (Table 3, 4 poles), with unit DC gain."""

BUILTIN_PLANTS: dict[str, ContinuousPlant] = {MODEL_1.name: MODEL_1, MODEL_2.name: MODEL_2}
TABLE3_GAINS: dict[str, float] = {'model1': 1.155e6, 'model2': 3.834e8}


def table3_dc_gain(name: str) -> float:
    """DC gain the rounded Table 3 gain would give, ``K_table / prod(-p_i)``."""
    plant = BUILTIN_PLANTS[name]
    return TABLE3_GAINS[name] / plant.k_gain


@dataclass(frozen=True, kw_only=True)
class Specimen:
    """A linear spring-mass specimen (the paper's test bed, Fig. 2).

    Attributes:
        mass_kg: Moving mass (580 kg in the paper).
        stiffness_n_per_m: Spring stiffness (8 kips/in = 1403 kN/m).
        damping_n_s_per_m: Viscous damping (not given by the paper; 0 by default).

    """

    mass_kg: float = 580.0
    stiffness_n_per_m: float = 1.403e6
    damping_n_s_per_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ('mass_kg', 'stiffness_n_per_m', 'damping_n_s_per_m'):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                msg = f'specimen.{name} must be finite and >= 0, got {value!r}'
                raise PlantError(msg)

    @property
    def natural_frequency_hz(self) -> float:
        """``sqrt(k/m) / 2 pi``."""
        return float(np.sqrt(self.stiffness_n_per_m / self.mass_kg) / (2 * np.pi))

    def restoring_force(self, displacement: float, velocity: float, acceleration: float) -> float:
        """``k x + c v + m a`` in N."""
        return (
            self.stiffness_n_per_m * displacement
            + self.damping_n_s_per_m * velocity
            + self.mass_kg * acceleration
        )


@dataclass(frozen=True, kw_only=True)
class DiscretePlant:
    """The plant discretised at the loop rate, with displacement, velocity and acceleration.

    ``x[k+1] = A x[k] + B u[k]``; outputs ``y = C x[k+1]`` (rows: displacement, velocity,
    acceleration), i.e. the state at the end of the interval over which ``u[k]`` is held.

    Attributes:
        name: Label.
        rate_hz: Loop rate.
        a: State matrix, shape ``(n, n)``.
        b: Input vector, shape ``(n,)``.
        c: Output matrix, shape ``(3, n)``.
        d: Direct term of each output, shape ``(3,)``.

    """

    name: str
    rate_hz: float
    a: FloatArray = field(repr=False)
    b: FloatArray = field(repr=False)
    c: FloatArray = field(repr=False)
    d: FloatArray = field(repr=False)

    @classmethod
    def from_continuous(cls, plant: ContinuousPlant, *, rate_hz: float) -> DiscretePlant:
        """Discretise exactly (zero-order hold) at ``rate_hz``.

        The continuous realisation has the derivatives of the displacement as states, scaled
        by a characteristic frequency ``w`` (geometric mean of |p_i|) so that the matrices are
        well conditioned: ``z_i = y^(i) / w^i``.
        """
        if not np.isfinite(rate_hz) or rate_hz <= 0:
            msg = f'loop rate must be positive, got {rate_hz!r}'
            raise PlantError(msg)
        n = plant.order
        den = plant.denominator()  # s^n + den[1] s^(n-1) + ... + den[n]
        w = float(np.exp(np.mean(np.log(np.abs(np.asarray(plant.poles))))))
        a_c = np.zeros((n, n))
        a_c[: n - 1, 1:] = np.eye(n - 1) * w
        # z_{n-1}' = y^(n) / w^(n-1) = (-sum_j den[n-j] w^j z_j + K u) / w^(n-1)
        a_c[n - 1, :] = [-den[n - j] * w**j / w ** (n - 1) for j in range(n)]
        b_c = np.zeros((n, 1))
        b_c[n - 1, 0] = plant.k_gain / w ** (n - 1)
        c_c = np.zeros((3, n))
        d_c = np.zeros((3, 1))
        for order in range(3):
            if order < n:
                c_c[order, order] = w**order
            else:  # derivative n of an n-pole plant: y^(n) = w^(n) z_{n-1}' with a direct term
                c_c[order, :] = a_c[n - 1, :] * w ** (n - 1)
                d_c[order, 0] = plant.k_gain
        a_d, b_d, _, _, _ = cont2discrete((a_c, b_c, c_c, d_c), 1.0 / rate_hz, method='zoh')
        # Outputs are taken at the end of the hold: y = C (A_d x + B_d u) + D u.
        return cls(
            name=plant.name,
            rate_hz=float(rate_hz),
            a=np.asarray(a_d, dtype=float),
            b=np.asarray(b_d, dtype=float).reshape(-1),
            c=c_c,
            d=d_c.reshape(-1),
        )

    @property
    def order(self) -> int:
        """Number of states."""
        return int(self.a.shape[0])

    def transfer_function(self) -> tuple[FloatArray, FloatArray]:
        """Command-to-displacement transfer function ``(num, den)`` in powers of ``z^-1``.

        With ``y_k = C x_{k+1} + D u_k`` the plant is the standard state-space model
        ``(A, B, C A, C B + D)``; numerator and denominator have the same degree, so their
        coefficient lists read equally in powers of ``z`` or of ``z^-1``.
        """
        c = self.c[:1]
        num, den = ss2tf(
            self.a,
            self.b.reshape(-1, 1),
            c @ self.a,
            c @ self.b.reshape(-1, 1) + self.d[:1].reshape(1, 1),
        )
        num = np.asarray(num[0], dtype=float)
        # The ZOH numerator has degree n - 1 in z^-1; drop the round-off left in the last term.
        while num.size > 1 and abs(num[-1]) <= 1e-12 * np.max(np.abs(num)):
            num = num[:-1]
        return num, np.asarray(den, dtype=float)

    def frequency_response(self, freqs_hz: npt.ArrayLike) -> npt.NDArray[np.complex128]:
        """Discrete frequency response from command to displacement at ``freqs_hz``."""
        num, den = self.transfer_function()
        zinv = np.exp(-2j * np.pi * np.asarray(freqs_hz, dtype=float) / self.rate_hz)
        return np.polyval(num[::-1], zinv) / np.polyval(den[::-1], zinv)


@dataclass(frozen=True, kw_only=True)
class Measurement:
    """One step's measurement: displacement (m), velocity (m/s), restoring force (N)."""

    displacement: float
    velocity: float
    force: float


@dataclass(frozen=True, kw_only=True)
class MeasurementSeries:
    """Measurements of a whole run as arrays."""

    displacement: FloatArray
    velocity: FloatArray
    force: FloatArray


class ActuatorSimulator:
    """The actuator-specimen plant advanced one loop step at a time.

    Args:
        plant: The discretised plant.
        specimen: The specimen whose restoring force is measured.

    """

    def __init__(self, *, plant: DiscretePlant, specimen: Specimen) -> None:
        self.plant = plant
        self.specimen = specimen
        self._state = np.zeros(plant.order)

    def reset(self) -> None:
        """Return to rest (zero state)."""
        self._state = np.zeros(self.plant.order)

    def step(self, command: float) -> Measurement:
        """Hold ``command`` (m) over one interval and measure at its end."""
        plant = self.plant
        self._state = plant.a @ self._state + plant.b * command
        x, v, acc = plant.c @ self._state + plant.d * command
        force = self.specimen.restoring_force(float(x), float(v), float(acc))
        return Measurement(displacement=float(x), velocity=float(v), force=force)

    def run(self, commands: npt.ArrayLike) -> MeasurementSeries:
        """Apply a whole command history with :meth:`step` (the same arithmetic as the node)."""
        cmds = np.asarray(commands, dtype=float).reshape(-1)
        out = np.empty((3, cmds.size))
        for k, u in enumerate(cmds):
            m = self.step(float(u))
            out[:, k] = (m.displacement, m.velocity, m.force)
        return MeasurementSeries(displacement=out[0], velocity=out[1], force=out[2])
