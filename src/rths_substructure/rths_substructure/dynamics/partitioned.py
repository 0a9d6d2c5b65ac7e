"""The vRTHS benchmark's partitioned structure (Silva, Gomez, Dyke et al., MSSP 2020).

The reference structure is a three-storey frame condensed to 3 DOF,
``M x'' + C x' + K x = -M iota xg''`` with ``iota = [1, 1, 1]``. The experimental substructure
(the specimen: ``me = 29.13 kg``, ``ke = 1190e3 N/m``, ``ce = 2 * 0.0097 * sqrt(ke me)``) sits
at one DOF (DOF 1 of the benchmark, ``experimental_dof = 0`` here); ``ME, KE, CE`` are zero
except their ``(dof, dof)`` entry, and the numerical substructure is ``MN = M - ME``,
``KN = K - KE``, ``CN = C - CE``. A building-case file (``config/vrths/case_n.yaml``) gives
``M, K, C``, the DOF and the specimen.

The numerical substructure runs in state space, ``z = [x; x']``::

    z' = A z + B [xg''; fe]
    A = [[0, I], [-MN^-1 KN, -MN^-1 CN]]
    B = [[0, 0], [-MN^-1 M iota, -MN^-1 e_dof]]

where ``fe`` is the measured force of the specimen at the DOF. Both inputs are held over each
sample interval (zero-order hold) and the system is discretised exactly for that hold
(``scipy.linalg.expm`` of the augmented matrix). As in the benchmark's Simulink model, the
measured force reaches the numerical substructure through a one-sample delay: the force used
over interval ``k`` (from step ``k`` to ``k + 1``) is the one measured at step ``k - 1``, and
zero over interval 0.

:func:`reference_response` is the whole structure (specimen included in ``M, K, C``) under the
same held ground acceleration, discretised the same way: what the criteria compare the
partitioned test with.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Protocol

import numpy as np
import numpy.typing as npt

from rths_msgs_py.arrays import FloatArray, all_finite
from rths_msgs_py.models.lti import zero_order_hold
from rths_substructure.dynamics.frame_cases import FrameCase, PartitionError
from rths_substructure.dynamics.integrators import IntegrationError
from rths_substructure.dynamics.signals import resample_linear

__all__ = [
    'PartitionedLoop',
    'PartitionedStepper',
    'PartitionedSubstructure',
    'ground_motion',
    'numerical_state_space',
    'reference_response',
    'reference_specimen_force',
    'reference_state_space',
    'reference_states',
    'zoh',
]


def ground_motion(path: Path, *, scale: float, rate_hz: float) -> FloatArray:
    """A benchmark ground acceleration at the loop rate, in m/s^2, times ``scale``.

    The file is a CSV ``time_s,accel_m_per_s2`` (one header line, time increasing from 0;
    ``data/ground_motions/vrths/``). The record is linearly interpolated at ``k / rate_hz``
    for ``k = 0, 1, ...`` up to its last time, then multiplied by ``scale`` (the benchmark's
    ``eq_intensity = 0.4``).

    Raises:
        PartitionError: Missing file, a line that is not two numbers, time not starting at 0
            or not increasing (``FILE:LINE: reason``), or a bad ``scale`` or ``rate_hz``.

    """
    if not math.isfinite(scale):
        msg = f'scale: must be a finite number, got {scale!r}'
        raise PartitionError(msg)
    if not math.isfinite(rate_hz) or rate_hz <= 0:
        msg = f'rate_hz: must be a positive number, got {rate_hz!r}'
        raise PartitionError(msg)
    if not path.is_file():
        msg = f'{path}: no such ground-motion file'
        raise PartitionError(msg)
    rows: list[tuple[float, float]] = []
    lines = path.read_text(encoding='utf-8').splitlines()
    for number, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        fields = line.split(',')
        try:
            t, a = (float(f) for f in fields) if len(fields) == 2 else (math.nan, math.nan)
        except ValueError:
            t, a = math.nan, math.nan
        if not (math.isfinite(t) and math.isfinite(a)):
            msg = f'{path}:{number}: expected two numbers "time_s,accel_m_per_s2", got {line!r}'
            raise PartitionError(msg)
        if rows and t <= rows[-1][0]:
            msg = f'{path}:{number}: time {t} s does not increase'
            raise PartitionError(msg)
        if not rows and abs(t) > 1e-9:
            msg = f'{path}:{number}: the record must start at time 0, got {t} s'
            raise PartitionError(msg)
        rows.append((t, a))
    if len(rows) < 2:
        msg = f'{path}: fewer than two samples'
        raise PartitionError(msg)
    data = np.array(rows)
    return scale * resample_linear(data[:, 0], data[:, 1], rate_hz)


def numerical_state_space(case: FrameCase) -> tuple[FloatArray, FloatArray]:
    """``(A, B)`` of the numerical substructure, inputs ``[xg'', fe]`` (fe at the DOF)."""
    mn, kn, cn = case.numerical()
    n = case.size
    e_dof = np.zeros(n)
    e_dof[case.experimental_dof] = 1.0
    inputs = np.column_stack([case.m @ np.ones(n), e_dof])
    return _second_order(mn, kn, cn, inputs)


def reference_state_space(case: FrameCase) -> tuple[FloatArray, FloatArray]:
    """``(A, B)`` of the whole structure (specimen included), input ``xg''``."""
    return _second_order(case.m, case.k, case.c, (case.m @ np.ones(case.size))[:, None])


def _second_order(
    m: FloatArray, k: FloatArray, c: FloatArray, loads: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``M x'' + C x' + K x = -loads u`` as ``z' = A z + B u``, ``z = [x; x']``."""
    n = m.shape[0]
    m_inv = np.linalg.inv(m)
    a = np.block([[np.zeros((n, n)), np.eye(n)], [-m_inv @ k, -m_inv @ c]])
    b = np.vstack([np.zeros((n, loads.shape[1])), -m_inv @ loads])
    return a, b


def zoh(a: FloatArray, b: FloatArray, *, rate_hz: float) -> tuple[FloatArray, FloatArray]:
    """Exact zero-order hold over one loop step (``models.lti.zero_order_hold``).

    Raises:
        PartitionError: A rate that is not a positive number.

    """
    if not math.isfinite(rate_hz) or rate_hz <= 0:
        msg = f'rate_hz: must be a positive number, got {rate_hz!r}'
        raise PartitionError(msg)
    return zero_order_hold(a, b, 1.0 / rate_hz)


def _ground(ground_accel: npt.ArrayLike) -> FloatArray:
    ag = np.asarray(ground_accel, dtype=float)
    if ag.ndim != 1 or ag.size == 0 or not np.all(np.isfinite(ag)):
        msg = 'ground_accel: expected a non-empty 1-D array of finite accelerations (m/s^2)'
        raise PartitionError(msg)
    return ag


class PartitionedSubstructure:
    """The numerical substructure of the benchmark, one loop step at a time.

    Step ``k`` (``0 <= k < steps``) of a test::

        x = sub.target           # DOF experimental_dof at step k: the transfer system's target
        f = ...                  # the specimen force measured at step k
        sub.advance(f)           # step k -> k + 1

    ``advance`` integrates interval ``k`` exactly with the ground acceleration of step ``k``
    and the force measured at step ``k - 1`` (0 over interval 0), both held; the force passed
    at step ``k`` is used over interval ``k + 1``. This is the benchmark's one-sample delay on
    the measured force.
    """

    def __init__(self, case: FrameCase, *, ground_accel: FloatArray, rate_hz: float) -> None:
        """Start at rest at step 0.

        Args:
            case: The building case.
            ground_accel: Ground acceleration in m/s^2, one sample per step (already scaled).
            rate_hz: Loop rate; the ZOH step is ``1 / rate_hz``.

        Raises:
            PartitionError: An empty or non-finite ``ground_accel``, or a bad ``rate_hz``.

        """
        self._ag = _ground(ground_accel)
        self.case = case
        self.rate_hz = float(rate_hz)
        self._ad, bd = zoh(*numerical_state_space(case), rate_hz=rate_hz)
        self._bd_ground = bd[:, 0].copy()
        self._bd_force = bd[:, 1].copy()
        self._z = np.zeros(2 * case.size)
        self._force = 0.0
        self._k = 0

    @property
    def discrete(self) -> tuple[FloatArray, FloatArray]:
        """``(Ad, Bd)`` of the ZOH discretisation (inputs ``[xg'', fe]``), copies."""
        return self._ad.copy(), np.column_stack([self._bd_ground, self._bd_force])

    @property
    def step(self) -> int:
        """The current step ``k`` (0 before the first ``advance``)."""
        return self._k

    @property
    def steps(self) -> int:
        """Number of steps of the test: the ground record's length."""
        return int(self._ag.size)

    @property
    def target(self) -> float:
        """Displacement (m) of the numerical DOF ``experimental_dof`` at step ``k``."""
        return float(self._z[self.case.experimental_dof])

    @property
    def floors(self) -> FloatArray:
        """The numerical displacements (m) at step ``k`` (a copy, one per DOF)."""
        return self._z[: self.case.size].copy()

    @property
    def state(self) -> FloatArray:
        """``z_k = [x; x']`` at step ``k`` (a copy)."""
        return self._z.copy()

    def advance(self, measured_force: float) -> None:
        """Close step ``k`` with the force (N) measured at step ``k``, and move to ``k + 1``.

        Interval ``k`` uses the force measured at step ``k - 1`` (one-sample delay, 0 for
        ``k = 0``); ``measured_force`` is kept for interval ``k + 1``.

        Raises:
            PartitionError: A non-finite force, or a call after the last step.

        """
        if not math.isfinite(measured_force):
            msg = f'measured_force: must be finite, got {measured_force!r} at step {self._k}'
            raise PartitionError(msg)
        if self._k >= self._ag.size:
            msg = f'advance: the test has {self._ag.size} steps and they are all closed'
            raise PartitionError(msg)
        self._z = (
            self._ad @ self._z + self._bd_ground * self._ag[self._k] + self._bd_force * self._force
        )
        self._force = float(measured_force)
        self._k += 1
        if not all_finite(self._z):
            msg = f'integration: the state is not finite after step {self._k - 1}'
            raise IntegrationError(msg)


def reference_states(case: FrameCase, *, ground_accel: FloatArray, rate_hz: float) -> FloatArray:
    """The whole structure's states ``z_k = [x; x']``, shape ``(steps, 2 n)``, row ``k`` at ``k``.

    ``M x'' + C x' + K x = -M iota xg''`` (specimen included), from rest, with ``xg''`` held
    over each interval and discretised exactly (ZOH): the same sampling as
    :attr:`PartitionedSubstructure.floors`.

    Raises:
        PartitionError: An empty or non-finite ``ground_accel``, or a bad ``rate_hz``.

    """
    ag = _ground(ground_accel)
    ad, bd = zoh(*reference_state_space(case), rate_hz=rate_hz)
    out = np.empty((ag.size, 2 * case.size))
    z = np.zeros(2 * case.size)
    b = bd[:, 0]
    for k in range(ag.size):
        out[k] = z
        z = ad @ z + b * ag[k]
    return out


def reference_response(case: FrameCase, *, ground_accel: FloatArray, rate_hz: float) -> FloatArray:
    """The whole structure's displacements (m), shape ``(steps, n)``: :func:`reference_states`."""
    return reference_states(case, ground_accel=ground_accel, rate_hz=rate_hz)[:, : case.size]


def reference_specimen_force(
    case: FrameCase, states: FloatArray, *, ground_accel: FloatArray
) -> FloatArray:
    """The force the specimen takes in the whole structure, ``me x'' + ce x' + ke x`` at its DOF.

    What the actuator's load cell would read if the transfer system were perfect (relative
    motion; the specimen's share of the earthquake force is applied numerically), with
    ``x'' = -M^-1 (C x' + K x) - iota xg''`` from the states of :func:`reference_states`.
    """
    n, d = case.size, case.experimental_dof
    x, v = states[:, :n], states[:, n:]
    accel = (
        -np.linalg.solve(case.m, (x @ case.k.T + v @ case.c.T).T).T
        - _ground(ground_accel)[: states.shape[0], None]
    )
    return (
        case.specimen_mass_kg * accel[:, d]
        + case.specimen_damping_n_s_per_m * v[:, d]
        + case.specimen_stiffness_n_per_m * x[:, d]
    )


class PartitionedStepper(Protocol):
    """What steps the numerical substructure of a partitioned test, one loop step at a time.

    :class:`PartitionedSubstructure` (the benchmark's exact discretisation) or an OpenSees
    model of it (:class:`~rths_substructure.dynamics.opensees_stepping.OpenSeesStepper`).
    """

    @property
    def step(self) -> int:
        """The current step ``k``."""
        ...

    @property
    def steps(self) -> int:
        """Steps of the test."""
        ...

    @property
    def rate_hz(self) -> float:
        """The loop rate."""
        ...

    @property
    def target(self) -> float:
        """The experimental DOF's displacement at step ``k`` (m)."""
        ...

    @property
    def floors(self) -> FloatArray:
        """The numerical displacements at step ``k`` (m), one per DOF."""
        ...

    def advance(self, measured_force: float, /) -> object:
        """Close step ``k`` with a force (N) and move to ``k + 1``.

        Raises:
            IntegrationError: The state became non-finite.

        """
        ...


class PartitionedLoop:
    """The partitioned frame as the node graph steps it: a measurement in, the next target out.

    The graph's measurement of step ``k`` is taken at the end of command ``k``'s hold, at tick
    ``k + 1``; the benchmark closes tick ``k`` with the force sampled at tick ``k``, which is
    the graph's measurement of step ``k - 1``. So this loop holds one measurement back:
    :meth:`advance` with the force of measurement ``k`` closes step ``k`` with that of
    measurement ``k - 1`` (0 at step 0), and the graph performs the in-process benchmark's
    arithmetic (:func:`rths_substructure.studies.vrths.run_trial`) step for step. An OpenSees
    stepper closes step ``k`` with that force at once (its integrator's own timing, no
    further sample of delay).
    """

    def __init__(self, substructure: PartitionedStepper) -> None:
        self._sub = substructure
        self._held = 0.0

    @property
    def step(self) -> int:
        """The step whose measurement is awaited."""
        return self._sub.step

    @property
    def steps(self) -> int:
        """Steps of the test."""
        return self._sub.steps

    @property
    def rate_hz(self) -> float:
        """The loop rate."""
        return self._sub.rate_hz

    @property
    def floors(self) -> FloatArray:
        """The numerical displacements at the current step (m)."""
        return self._sub.floors

    def desired(self) -> float:
        """The target of the current step (m)."""
        return self._sub.target

    def advance(self, force: float) -> float:
        """Take measurement ``k``'s force, close step ``k``; return step ``k + 1``'s target.

        Raises:
            IntegrationError: A non-finite force or state (the step and the force named).

        """
        if not math.isfinite(force):
            msg = f'integration: measured force {force!r} at step {self._sub.step} is not finite'
            raise IntegrationError(msg)
        held, self._held = self._held, float(force)
        self._sub.advance(held)
        return self._sub.target
