"""Specimens that change during a test: a scheduled stiffness and the Bouc-Wen hysteresis.

:class:`StiffnessSchedule` is a list of ``(time_s, factor)`` points for the specimen's stiffness
factor (1 = nominal), stepped (the factor holds from each time on) or ramped (linear between
points, held on a fine schedule of constant segments). :func:`factor_changes` turns it into the
loop steps at which the factor changes, so the simulator compares one integer per step and
re-discretises nothing while it runs: every plant a schedule needs is built beforehand.

:class:`BoucWen` is the hysteretic specimen of Wen (1976) in the normalised form of the survey by
Ismail, Ikhouane and Rodellar (2009), Eqs. (1)-(2)::

    F = alpha k x + (1 - alpha) k x_y z
    x_y dz/dt = A x' - beta |x'| |z|^(n-1) z - gamma x' |z|^n

with ``z`` dimensionless, ``x_y`` the yield displacement, ``alpha`` the post-yield stiffness
ratio. The model is rate-independent: along a monotonic path ``dz/du = A - |z|^n (gamma + beta
sgn(u' z))`` with ``u = x / x_y``, which :meth:`BoucWen.advance` integrates by RK4 in ``u`` over
each (sub-)step's displacement increment. The ultimate value on a monotonic loading is
``z_u = (A / (beta + gamma))^(1/n)``.

References:
    Y.-K. Wen, Method for random vibration of hysteretic systems, J. Eng. Mech. Div. ASCE 102
    (1976) 249-263. M. Ismail, F. Ikhouane, J. Rodellar, The hysteresis Bouc-Wen model, a
    survey, Arch. Comput. Methods Eng. 16 (2009) 161-188.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol

from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.models.plants import DiscretePlant, PlantError

__all__ = [
    'SCHEDULE_MODES',
    'SPECIMEN_MODELS',
    'BoucWen',
    'HystereticPlant',
    'PhysicalPlant',
    'ScheduleMode',
    'SpecimenError',
    'SpecimenModel',
    'StiffnessSchedule',
    'factor_changes',
]

ScheduleMode = Literal['step', 'ramp']
SCHEDULE_MODES: tuple[ScheduleMode, ...] = ('step', 'ramp')
SpecimenModel = Literal['linear', 'bouc_wen']
SPECIMEN_MODELS: tuple[SpecimenModel, ...] = ('linear', 'bouc_wen')

MAX_SCHEDULE_CHANGES = 4096
"""At most this many factor changes: each distinct factor of a physical plant is one ``expm``."""


class SpecimenError(PlantError):
    """A specimen's schedule or hysteresis parameters are refused; the message names the field."""


@dataclass(frozen=True, kw_only=True)
class StiffnessSchedule:
    """The specimen's stiffness factor over time (empty: no change).

    Attributes:
        times_s: Times of the points, increasing, >= 0.
        factors: Stiffness factors at those times, > 0 (1 = nominal).
        mode: ``step``: the factor of each point holds from its time on (1 before the first).
            ``ramp``: linear between consecutive points, 1 before the first, the last after it.
        ramp_step_s: A ramp is held constant over segments this long (0: every loop step), each
            at the ramp's value at the segment's midpoint.

    """

    times_s: tuple[float, ...] = ()
    factors: tuple[float, ...] = ()
    mode: ScheduleMode = 'step'
    ramp_step_s: float = 0.01

    def __post_init__(self) -> None:
        times = tuple(float(t) for t in self.times_s)
        factors = tuple(float(f) for f in self.factors)
        object.__setattr__(self, 'times_s', times)
        object.__setattr__(self, 'factors', factors)
        if len(times) != len(factors):
            msg = (
                f'specimen.schedule.factors: must have one factor per time '
                f'({len(times)} times_s), got {len(factors)}'
            )
            raise SpecimenError(msg)
        for i, t in enumerate(times):
            if not math.isfinite(t) or t < 0:
                msg = f'specimen.schedule.times_s[{i}]: must be finite and >= 0, got {t!r}'
                raise SpecimenError(msg)
            if i and t <= times[i - 1]:
                msg = (
                    f'specimen.schedule.times_s[{i}]: must be increasing, got {t!r} after '
                    f'{times[i - 1]!r}'
                )
                raise SpecimenError(msg)
        for i, f in enumerate(factors):
            if not math.isfinite(f) or f <= 0:
                msg = f'specimen.schedule.factors[{i}]: must be finite and > 0, got {f!r}'
                raise SpecimenError(msg)
        if self.mode not in SCHEDULE_MODES:
            msg = f'specimen.schedule_mode: must be one of step, ramp, got {self.mode!r}'
            raise SpecimenError(msg)
        if not math.isfinite(self.ramp_step_s) or self.ramp_step_s < 0:
            msg = f'specimen.schedule.ramp_step_s: must be >= 0, got {self.ramp_step_s!r}'
            raise SpecimenError(msg)

    @property
    def empty(self) -> bool:
        """Whether the stiffness never changes."""
        return all(f == 1.0 for f in self.factors)

    def factor_at(self, t: float) -> float:
        """The scheduled factor at time ``t`` (s), before the ramp is held in segments."""
        times, factors = self.times_s, self.factors
        if not times or t < times[0]:
            return 1.0
        i = max(j for j, tj in enumerate(times) if tj <= t)
        if self.mode == 'step' or i == len(times) - 1:
            return factors[i]
        w = (t - times[i]) / (times[i + 1] - times[i])
        return factors[i] + w * (factors[i + 1] - factors[i])


def _first_step(t: float, rate_hz: float) -> int:
    """The first loop step whose hold starts at or after ``t``."""
    return max(0, math.ceil(t * rate_hz - 1e-9))


def factor_changes(schedule: StiffnessSchedule, *, rate_hz: float) -> tuple[tuple[int, float], ...]:
    """``(step, factor)``: from loop step ``step`` on, the stiffness factor is ``factor``.

    Step ``k`` holds its command over ``[k dt, (k + 1) dt)``; its factor is the one at ``k dt``
    (``step``) or the ramp's at the midpoint of the constant segment it lies in (``ramp``).
    Consecutive equal factors are merged; the factor before the first change is 1.

    Raises:
        SpecimenError: More than :data:`MAX_SCHEDULE_CHANGES` changes.

    """
    raw: list[tuple[int, float]] = []
    times, factors = schedule.times_s, schedule.factors
    for i, (t, f) in enumerate(zip(times, factors, strict=True)):
        start = _first_step(t, rate_hz)
        if schedule.mode == 'step' or i == len(times) - 1 or factors[i + 1] == f:
            raw.append((start, f))
            continue
        end = _first_step(times[i + 1], rate_hz)
        seg = max(1, round(schedule.ramp_step_s * rate_hz))
        for k in range(start, end, seg):
            mid = 0.5 * (k + min(k + seg, end)) / rate_hz
            raw.append((k, schedule.factor_at(mid)))
        if len(raw) > MAX_SCHEDULE_CHANGES:
            break
    changes: list[tuple[int, float]] = []
    for step, f in raw:
        if changes and changes[-1][0] == step:
            changes.pop()  # a later point at the same step wins
        if (changes[-1][1] if changes else 1.0) != f:
            changes.append((step, f))
    if len(changes) > MAX_SCHEDULE_CHANGES:
        msg = (
            f'specimen.schedule.ramp_step_s: the schedule changes the stiffness more than '
            f'{MAX_SCHEDULE_CHANGES} times at {rate_hz:g} Hz; hold the ramp over longer segments'
        )
        raise SpecimenError(msg)
    return tuple(changes)


@dataclass(frozen=True, kw_only=True)
class BoucWen:
    """The Bouc-Wen hysteretic specimen, normalised form (Ismail et al. 2009, Eqs. 1-2).

    Attributes:
        alpha: Post-yield stiffness ratio, 0..1 (1: the linear specimen).
        a: ``A``, > 0 (with ``A = 1`` and ``beta + gamma = 1`` the ultimate ``z`` is 1).
        beta: ``beta``, with ``beta + gamma > 0`` and ``beta - gamma >= 0`` (the survey's
            bounded, dissipative class).
        gamma: ``gamma``.
        n: Smoothness of the transition, >= 1.
        yield_displacement_m: ``x_y`` in m, > 0.
        substeps: Sub-steps per loop step (RK4 in displacement; with a physical plant also the
            sub-steps of the coupling).

    """

    alpha: float = 0.1
    a: float = 1.0
    beta: float = 0.5
    gamma: float = 0.5
    n: float = 1.0
    yield_displacement_m: float = 0.005
    substeps: int = 4

    def __post_init__(self) -> None:
        p = 'specimen.bouc_wen.'
        checks = (
            ('alpha', 0.0 <= self.alpha <= 1.0, 'must be in 0 .. 1'),
            ('A', self.a > 0, 'must be > 0'),
            ('beta', self.beta + self.gamma > 0, 'beta + gamma must be > 0'),
            ('gamma', self.beta - self.gamma >= 0, 'beta - gamma must be >= 0'),
            ('n', self.n >= 1, 'must be >= 1'),
            ('yield_displacement_m', self.yield_displacement_m > 0, 'must be > 0'),
            ('substeps', self.substeps >= 1, 'must be >= 1'),
        )
        for name, ok, why in checks:
            value = getattr(self, 'a' if name == 'A' else name)
            if not math.isfinite(value) or not ok:
                msg = f'{p}{name}: {why}, got {value!r}'
                raise SpecimenError(msg)

    @property
    def ultimate_z(self) -> float:
        """``z_u = (A / (beta + gamma))^(1/n)``, the bound of ``z`` on a monotonic loading."""
        return (self.a / (self.beta + self.gamma)) ** (1.0 / self.n)

    def advance(self, z: float, du: float, *, steps: int = 0) -> float:
        """``z`` after a monotonic displacement increment ``du`` (in units of ``x_y``).

        RK4 in ``u`` of ``dz/du = A - |z|^n (gamma + beta sgn(du z))``, ``steps`` steps
        (0: :attr:`substeps`).
        """
        if du == 0.0:
            return z
        a, beta, gamma, n = self.a, self.beta, self.gamma, self.n
        b = beta if du > 0 else -beta  # beta sgn(du); times sgn(z) below
        count = steps or self.substeps
        h = du / count
        for _ in range(count):
            k1 = a - abs(z) ** n * (gamma + (b if z >= 0.0 else -b))
            z2 = z + 0.5 * h * k1
            k2 = a - abs(z2) ** n * (gamma + (b if z2 >= 0.0 else -b))
            z3 = z + 0.5 * h * k2
            k3 = a - abs(z3) ** n * (gamma + (b if z3 >= 0.0 else -b))
            z4 = z + h * k3
            k4 = a - abs(z4) ** n * (gamma + (b if z4 >= 0.0 else -b))
            z += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return z


@dataclass(frozen=True, kw_only=True)
class HystereticPlant:
    """A physical plant over one sub-step with a second input, the specimen's hysteretic force.

    ``x+ = phi x + g_u v + g_f f_h`` (both inputs held over the sub-step, exact ZOH); the outputs
    ``[x, x', x'', F] = c x + d_f f_h`` at any instant.

    Attributes:
        substeps: Sub-steps per loop step.
        phi: ``e^{A h}`` with ``h = dt / substeps``.
        g_u: Command input over the sub-step.
        g_f: Hysteretic-force input over the sub-step.
        c: Continuous output matrix ``(4, n)``.
        d_f: The hysteretic force's direct term on the outputs ``(4,)``.
        displacement_state: Index of the specimen's displacement in the state.

    """

    substeps: int
    phi: FloatArray = field(repr=False)
    g_u: FloatArray = field(repr=False)
    g_f: FloatArray = field(repr=False)
    c: FloatArray = field(repr=False)
    d_f: FloatArray = field(repr=False)
    displacement_state: int = 3


class PhysicalPlant(Protocol):
    """A physical model whose specimen is part of the states (the vRTHS transfer system)."""

    @property
    def stiffness_n_per_m(self) -> float:
        """The specimen's stiffness in the model."""
        ...

    def with_stiffness(self, stiffness_n_per_m: float) -> PhysicalPlant:
        """The same model with another specimen stiffness (damping and mass unchanged)."""
        ...

    def discretise(self, *, rate_hz: float) -> DiscretePlant:
        """Exact ZOH at the loop rate."""
        ...

    def discretise_stiffnesses(
        self, stiffnesses: Sequence[float], *, rate_hz: float
    ) -> list[DiscretePlant]:
        """:meth:`discretise` with each of these specimen stiffnesses (batched)."""
        ...

    def discretise_hysteretic(self, *, rate_hz: float, substeps: int) -> HystereticPlant:
        """Exact ZOH over a sub-step, with the hysteretic force as a second input."""
        ...
