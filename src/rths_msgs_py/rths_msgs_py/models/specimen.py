"""The specimen: a spring-mass test bed, its damping, and how it changes during a test.

:class:`Specimen` is the physical model of the experimental substructure the simulated
actuator loads and the numerical substructure is partitioned against (the paper's test bed,
Fig. 2): mass, stiffness, viscous damping (:func:`specimen_damping` from a damping ratio), a
stiffness schedule and an optional Bouc-Wen hysteresis.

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
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from rths_msgs_py.models.plants import PlantError

__all__ = [
    'SCHEDULE_MODES',
    'SPECIMEN_MODELS',
    'BoucWen',
    'ScheduleMode',
    'Specimen',
    'SpecimenError',
    'SpecimenModel',
    'StiffnessSchedule',
    'factor_changes',
    'specimen_damping',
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


def specimen_damping(*, mass_kg: float, stiffness_n_per_m: float, damping_ratio: float) -> float:
    """The specimen's viscous damping ``ce = 2 zeta sqrt(ke me)`` in N s/m.

    The benchmark's ``ce = 2 * 0.0097 * sqrt(ke * me)``; a perturbed trial draws ``ke`` and
    ``ce`` follows it.
    """
    return 2.0 * damping_ratio * math.sqrt(stiffness_n_per_m * mass_kg)


@dataclass(frozen=True, kw_only=True)
class Specimen:
    """A spring-mass specimen (the paper's test bed, Fig. 2), linear or hysteretic.

    Attributes:
        mass_kg: Moving mass (580 kg in the paper).
        stiffness_n_per_m: Spring stiffness (8 kips/in = 1403 kN/m); the initial stiffness ``k``
            of a Bouc-Wen specimen.
        damping_n_s_per_m: Viscous damping (not given by the paper; 0 by default).
        schedule: The stiffness factor over the test (empty: constant).
        bouc_wen: The hysteresis (``None``: the linear spring ``k x``).

    """

    mass_kg: float = 580.0
    stiffness_n_per_m: float = 1.403e6
    damping_n_s_per_m: float = 0.0
    schedule: StiffnessSchedule = field(default_factory=StiffnessSchedule)
    bouc_wen: BoucWen | None = None

    def __post_init__(self) -> None:
        for name in ('mass_kg', 'stiffness_n_per_m', 'damping_n_s_per_m'):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                msg = f'specimen.{name}: must be finite and >= 0, got {value!r}'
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
