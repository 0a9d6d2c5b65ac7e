"""The maRTHS benchmark's transfer system: two actuators, one coupler, a 2x2 identified plant.

The multi-axial RTHS benchmark (Condori Uribe et al., Front. Built Environ. 9:1270996, 2023)
imposes a translation and a rotation on one node of a frame through two horizontal actuators
on a rigid coupler. Its transfer system is a continuous 2x2 plant from the commands
``[u1, u2]`` to the actuator displacements ``[y1, y2]`` (both in mm), each entry
``H_ij(s) = k_ij prod(s - z) / prod(s - p)``: column 1 (command 1) with two zeros and two real
poles shared by ``H11`` and ``H21``, column 2 with two real poles shared by ``H12`` and ``H22``
and a zero each, and one lightly damped "frame" pole pair in every entry
(``config/marths/SOURCE.md``, section 3.2 of the benchmark's facts sheet).

:func:`trial_plant` gives a trial's plant: trial 1 the nominal one, a later trial each of its
nine poles and zeros scaled by ``1 + c N(0, 1)`` (the benchmark's relative deviations; one draw
scales the frame pole's real and imaginary parts alike, so its damping ratio is kept) and each
entry's gain set back to the nominal entry's DC gain. The draws come from a seeded NumPy
generator, nine per trial in the benchmark's order, so a trial is the same for a given seed.

:meth:`MarthsPlant.state_space` is a real modal realisation (8 states, column by column) and
:meth:`MarthsPlant.discretise` its exact zero-order hold at a loop rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from rths_msgs_py.arrays import ComplexArray, FloatArray
from rths_msgs_py.errors import RthsError
from rths_msgs_py.models.lti import state_space_response, zero_order_hold

__all__ = [
    'NOMINAL',
    'RELATIVE_DEVIATIONS',
    'ContinuousStateSpace',
    'DiscreteStateSpace',
    'MarthsPlant',
    'MarthsPlantError',
    'draw_plant',
    'sensor_noise_std_mm',
    'trial_plant',
]

TWO_PI = 2.0 * math.pi


class MarthsPlantError(RthsError, ValueError):
    """A plant, trial or rate that cannot be used; the message names it."""


@dataclass(frozen=True, kw_only=True)
class ContinuousStateSpace:
    """``x' = A x + B u``, ``y = C x + D u``.

    Attributes:
        a: ``A`` (n x n).
        b: ``B`` (n x inputs).
        c: ``C`` (outputs x n).
        d: ``D`` (outputs x inputs).

    """

    a: FloatArray
    b: FloatArray
    c: FloatArray
    d: FloatArray

    def frequency_response(self, frequencies_hz: npt.ArrayLike) -> ComplexArray:
        """``C (j w I - A)^-1 B + D`` at each frequency, shape ``(frequencies, out, in)``."""
        f = np.atleast_1d(np.asarray(frequencies_hz, dtype=float))
        return state_space_response(self.a, self.b, self.c, self.d, 1j * TWO_PI * f)


@dataclass(frozen=True, kw_only=True)
class DiscreteStateSpace:
    """``x_{k+1} = A x_k + B u_k``, ``y_k = C x_k + D u_k``, at ``rate_hz``."""

    a: FloatArray
    b: FloatArray
    c: FloatArray
    d: FloatArray
    rate_hz: float

    def frequency_response(self, frequencies_hz: npt.ArrayLike) -> ComplexArray:
        """``C (z I - A)^-1 B + D`` at ``z = e^{j w / rate}``, shape ``(frequencies, out, in)``."""
        f = np.atleast_1d(np.asarray(frequencies_hz, dtype=float))
        return state_space_response(
            self.a, self.b, self.c, self.d, np.exp(1j * TWO_PI * f / self.rate_hz)
        )


@dataclass(frozen=True, kw_only=True)
class MarthsPlant:
    """The 2x2 plant's poles, zeros and gains (rad/s; commands and displacements in mm).

    Attributes:
        column1_zeros: The two zeros of ``H11`` and ``H21`` (real, negative).
        column1_poles: The two real poles of column 1.
        column2_poles: The two real poles of column 2 (``H12``, ``H22``).
        h12_zero: ``H12``'s zero.
        h22_zero: ``H22``'s zero.
        frame_pole: The frame pole with a positive imaginary part (its conjugate is the other).
        gains: ``((k11, k12), (k21, k22))``.

    """

    column1_zeros: tuple[float, float]
    column1_poles: tuple[float, float]
    column2_poles: tuple[float, float]
    h12_zero: float
    h22_zero: float
    frame_pole: complex
    gains: tuple[tuple[float, float], tuple[float, float]]

    def entry(
        self, row: int, column: int
    ) -> tuple[tuple[complex, ...], tuple[complex, ...], float]:
        """``(zeros, poles, gain)`` of ``H_{row+1, column+1}`` (zero-based indices)."""
        pair = (self.frame_pole, self.frame_pole.conjugate())
        if column == 0:
            return tuple(self.column1_zeros), (*self.column1_poles, *pair), self.gains[row][0]
        zero = self.h12_zero if row == 0 else self.h22_zero
        return (zero,), (*self.column2_poles, *pair), self.gains[row][1]

    def zpk_response(self, frequencies_hz: npt.ArrayLike) -> ComplexArray:
        """Each entry's ``k prod(s - z) / prod(s - p)`` at ``s = j w``, shape ``(f, 2, 2)``."""
        s = 1j * TWO_PI * np.atleast_1d(np.asarray(frequencies_hz, dtype=float))
        out = np.empty((s.size, 2, 2), dtype=complex)
        for row in range(2):
            for column in range(2):
                zeros, poles, gain = self.entry(row, column)
                value = np.full(s.shape, gain, dtype=complex)
                for z in zeros:
                    value *= s - z
                for p in poles:
                    value /= s - p
                out[:, row, column] = value
        return out

    def dc_gain(self) -> FloatArray:
        """``H(0)``, 2 x 2."""
        return self.zpk_response([0.0])[0].real

    def state_space(self) -> ContinuousStateSpace:
        """A real modal realisation: per column, its two real poles and the frame pair (D = 0).

        The poles are distinct and far apart, so each entry's partial fractions are
        well conditioned: a real pole ``p`` is one state ``x' = p x + u`` read with the
        residue, the pair ``sigma +- j omega`` a 2 x 2 block read with twice the residue's
        real part and minus twice its imaginary part.
        """
        a = np.zeros((8, 8))
        b = np.zeros((8, 2))
        c = np.zeros((2, 8))
        for column in range(2):
            first = 4 * column
            _, poles, _ = self.entry(0, column)
            real_poles = (poles[0].real, poles[1].real)
            pole = complex(self.frame_pole)
            for k, p in enumerate(real_poles):
                a[first + k, first + k] = p
                b[first + k, column] = 1.0
            block = slice(first + 2, first + 4)
            a[block, block] = [[pole.real, pole.imag], [-pole.imag, pole.real]]
            b[first + 3, column] = 1.0
            for row in range(2):
                zeros, all_poles, gain = self.entry(row, column)
                residues = [_residue(zeros, all_poles, gain, index) for index in range(3)]
                c[row, first] = residues[0].real
                c[row, first + 1] = residues[1].real
                c[row, first + 2] = -2.0 * residues[2].imag
                c[row, first + 3] = 2.0 * residues[2].real
        return ContinuousStateSpace(a=a, b=b, c=c, d=np.zeros((2, 2)))

    def discretise(self, *, rate_hz: float) -> DiscreteStateSpace:
        """The exact zero-order hold of :meth:`state_space` over ``1 / rate_hz``.

        Raises:
            MarthsPlantError: A rate that is not a positive number.

        """
        if not math.isfinite(rate_hz) or rate_hz <= 0:
            msg = f'rate_hz: must be a positive number, got {rate_hz!r}'
            raise MarthsPlantError(msg)
        continuous = self.state_space()
        ad, bd = zero_order_hold(continuous.a, continuous.b, 1.0 / rate_hz)
        return DiscreteStateSpace(
            a=ad, b=bd, c=continuous.c.copy(), d=continuous.d.copy(), rate_hz=float(rate_hz)
        )


def _residue(
    zeros: tuple[complex, ...], poles: tuple[complex, ...], gain: float, index: int
) -> complex:
    """The residue of ``k prod(s - z) / prod(s - p)`` at its simple pole ``poles[index]``."""
    p = poles[index]
    value = complex(gain)
    for z in zeros:
        value *= p - z
    for k, other in enumerate(poles):
        if k != index:
            value /= p - other
    return value


NOMINAL = MarthsPlant(
    column1_zeros=(-120.0 * TWO_PI, -90.0 * TWO_PI),
    column1_poles=(-2.65 * TWO_PI, -40.0 * TWO_PI),
    column2_poles=(-3.5 * TWO_PI, -18.5 * TWO_PI),
    h12_zero=-3.0 * TWO_PI,
    h22_zero=-5.0 * TWO_PI,
    frame_pole=complex(-50.0, 63.0) * TWO_PI,
    gains=((2165.2, 4.5394e6), (349.95, 1.9238e7)),
)
"""The benchmark's nominal identified plant (trial 1)."""

RELATIVE_DEVIATIONS: tuple[tuple[str, float], ...] = (
    ('column 1 zero 1', 0.055),
    ('column 1 zero 2', 0.055),
    ('column 1 pole 1', 0.06),
    ('column 1 pole 2', 0.06),
    ('frame pole', 0.05),
    ('H12 zero', 0.03),
    ('column 2 pole 1', 0.03),
    ('column 2 pole 2', 0.03),
    ('H22 zero', 0.03),
)
"""The nine parameters a trial draws, in the benchmark's order, and their relative deviations."""


def draw_plant(draws: npt.ArrayLike, *, nominal: MarthsPlant = NOMINAL) -> MarthsPlant:
    """The plant for nine standard normal ``draws`` (in :data:`RELATIVE_DEVIATIONS`'s order).

    Each pole or zero ``p`` becomes ``p (1 + c n)``; each entry's gain is then set so that its
    DC gain is the nominal entry's.

    Raises:
        MarthsPlantError: Not nine finite numbers, or a draw that moves a pole or zero to 0 or
            across the imaginary axis (a plant that is no longer stable and minimum phase).

    """
    n = np.asarray(draws, dtype=float)
    if n.shape != (len(RELATIVE_DEVIATIONS),) or not np.all(np.isfinite(n)):
        msg = f'draws: expected {len(RELATIVE_DEVIATIONS)} finite numbers, got {n.tolist()!r}'
        raise MarthsPlantError(msg)
    factors = [1.0 + c * value for (_, c), value in zip(RELATIVE_DEVIATIONS, n, strict=True)]
    for (name, _), factor in zip(RELATIVE_DEVIATIONS, factors, strict=True):
        if factor <= 0.0:
            msg = f'draws: {name} scaled by {factor:.3g} is no longer in the left half-plane'
            raise MarthsPlantError(msg)
    unscaled = replace(
        nominal,
        column1_zeros=(
            nominal.column1_zeros[0] * factors[0],
            nominal.column1_zeros[1] * factors[1],
        ),
        column1_poles=(
            nominal.column1_poles[0] * factors[2],
            nominal.column1_poles[1] * factors[3],
        ),
        frame_pole=nominal.frame_pole * factors[4],
        h12_zero=nominal.h12_zero * factors[5],
        column2_poles=(
            nominal.column2_poles[0] * factors[6],
            nominal.column2_poles[1] * factors[7],
        ),
        h22_zero=nominal.h22_zero * factors[8],
    )
    target, reached = nominal.dc_gain(), unscaled.dc_gain()
    gains = tuple(
        tuple(
            float(nominal.gains[row][column] * abs(target[row, column] / reached[row, column]))
            for column in range(2)
        )
        for row in range(2)
    )
    return replace(unscaled, gains=gains)  # type: ignore[arg-type]


def trial_plant(trial: int, *, seed: int) -> MarthsPlant:
    """A trial's plant: trial 1 nominal, trial ``t > 1`` the ``(t - 1)``-th draw of ``seed``.

    The generator (``numpy.random.default_rng(seed)``) gives nine standard normals per
    uncertain trial, consecutively: trial 2 the first nine, trial 3 the next nine, and so on.

    Raises:
        MarthsPlantError: A trial below 1, or a seed that is not a non-negative integer.

    """
    if isinstance(trial, bool) or not isinstance(trial, int) or trial < 1:
        msg = f'trial: must be an integer from 1 (1: the nominal plant), got {trial!r}'
        raise MarthsPlantError(msg)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        msg = f'seed: must be a non-negative integer, got {seed!r}'
        raise MarthsPlantError(msg)
    if trial == 1:
        return NOMINAL
    size = len(RELATIVE_DEVIATIONS)
    normals = np.random.default_rng(seed).standard_normal(size * (trial - 1))
    return draw_plant(normals[-size:])


NOISE_POWER = 1.5e-7
"""The benchmark's band-limited white noise power on each measured displacement (mm^2 s)."""


def sensor_noise_std_mm(rate_hz: float) -> float:
    """The measured displacements' noise standard deviation at a loop rate: ``sqrt(P rate)``.

    Raises:
        MarthsPlantError: A rate that is not a positive number.

    """
    if not math.isfinite(rate_hz) or rate_hz <= 0:
        msg = f'rate_hz: must be a positive number, got {rate_hz!r}'
        raise MarthsPlantError(msg)
    return math.sqrt(NOISE_POWER * rate_hz)
