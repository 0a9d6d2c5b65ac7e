"""The maRTHS benchmark's test bed: two actuators, a rigid coupler and the "true" bay specimen.

The loop's other side in a multi-axial test, one step at a time, in the order the benchmark's
Simulink model computes it (the facts sheet's section 4): at the start of step ``k`` the two
strokes are sampled (the plant's output plus the sensor noise, one sequence on both channels
as the benchmark seeds it), the benchmark's own inverse kinematics turn them into the pose the
controller believes, and the specimen's restoring forces at that pose
(:class:`~rths_msgs_py.models.marths_specimen.BayForces`) go to the numerical substructure;
the step's commands are then held over the step by the plant's exact zero-order hold.

The same object runs a trial in process (:func:`rths_substructure.studies.marths.run_marths_trial`)
and in the ``actuator_sim`` node (``plant: marths``), so the two give the same numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.contract import MM_PER_M, ChannelSample, actuator_joint_names
from rths_msgs_py.errors import RthsError
from rths_msgs_py.models.coupler import Coupler
from rths_msgs_py.models.marths_plant import (
    DiscreteStateSpace,
    sensor_noise_std_mm,
    trial_plant,
)
from rths_msgs_py.models.marths_specimen import INTERFACE_JOINTS, BayForces

__all__ = ['BayMeasurement', 'MarthsTestBed', 'TestBedError']

NOISE_BLOCK = 4096
"""Sensor noise is drawn this many steps at a time (the same sequence as one draw)."""


class TestBedError(RthsError, ValueError):
    """A test bed that cannot be built (a bad trial, seed or rate); the message says why."""

    __test__ = False  # not a test class (pytest collects names starting with Test)


@dataclass(frozen=True, kw_only=True)
class BayMeasurement:
    """What the test bed measures at the start of a step.

    Attributes:
        strokes_mm: Each actuator's measured stroke (mm), sensor noise included.
        clean_mm: The same without the noise (the plant's output).
        pose: The pose the benchmark's inverse kinematics give from the measured strokes:
            ``(x m, theta rad)``, the rotation counter-clockwise.
        specimen: The specimen's ``(X, theta_1, theta_2)`` at that pose (its condensed joint 6
            included; m, rad counter-clockwise).
        forces: The restoring forces on the interface DOFs ``(F_x N, M_joint7 N m,
            M_joint6 N m)``, the finite-element model's signs.

    """

    strokes_mm: FloatArray
    clean_mm: FloatArray
    pose: tuple[float, float]
    specimen: tuple[float, float, float]
    forces: tuple[float, float, float]

    def as_sample(self, step: int) -> ChannelSample:
        """The ``/rths/measured`` message of this measurement, sampled at the start of ``step``.

        One joint per actuator (``actuator_1..n``: the stroke in m, no effort: ``nan``), then
        the interface DOFs the forces act on (:data:`INTERFACE_JOINTS`: the specimen's
        displacement there in ``position``, m and rad clockwise as the reference names them,
        and the force in ``effort``).
        """
        x, theta_1, theta_2 = self.specimen
        strokes = tuple(float(v) / MM_PER_M for v in self.strokes_mm)
        return ChannelSample(
            step=step,
            names=(*actuator_joint_names(len(strokes)), *INTERFACE_JOINTS),
            position=(*strokes, x, -theta_1, -theta_2),
            effort=(*(math.nan for _ in strokes), *self.forces),
        )


class MarthsTestBed:
    """The benchmark's plant (trial ``trial`` of its uncertainty), sensors and specimen.

    Args:
        coupler: The experimental setup between the node's pose and the strokes.
        trial: 1: the nominal plant; later: a draw of its uncertainty with ``seed``.
        seed: The plant draws' seed.
        rate_hz: The loop rate (the plant's exact zero-order hold at it).
        noise_seed: The sensor noise's seed (``None``: no noise). The nominal trial draws it
            from ``noise_seed`` (the benchmark's 123), trial ``t > 1`` from
            ``[noise_seed, seed, t]``, so that each trial has noise of its own (the benchmark
            draws a clock-based seed there).
        plant: A discrete plant from the commands to the strokes (mm) at ``rate_hz`` in place
            of the trial's (an identified model's, for a prediction).

    Raises:
        TestBedError: A trial, seed or rate the plant model refuses.

    """

    def __init__(
        self,
        *,
        coupler: Coupler,
        trial: int = 1,
        seed: int = 1,
        rate_hz: float,
        noise_seed: int | None,
        plant: DiscreteStateSpace | None = None,
    ) -> None:
        try:
            self._plant = (
                trial_plant(trial, seed=seed).discretise(rate_hz=rate_hz)
                if plant is None
                else plant
            )
            self._forces = BayForces(rate_hz=rate_hz)
        except ValueError as err:
            raise TestBedError(str(err)) from None
        plant_shape = (self._plant.c.shape[0], self._plant.b.shape[1])
        if self._plant.rate_hz != rate_hz or plant_shape != (coupler.channels,) * 2:
            msg = (
                f'plant: {plant_shape[1]} commands to {plant_shape[0]} strokes at '
                f'{self._plant.rate_hz:g} Hz; the setup has {coupler.channels} actuators at '
                f'{rate_hz:g} Hz'
            )
            raise TestBedError(msg)
        if np.any(self._plant.d != 0.0):
            msg = 'plant: a command reaches its stroke within the step (D is not 0)'
            raise TestBedError(msg)
        self.coupler = coupler
        self.trial = trial
        self._a, self._b, self._c = self._plant.a, self._plant.b, self._plant.c
        self._state = np.zeros(self._a.shape[0])
        self._rng = (
            None
            if noise_seed is None
            else np.random.default_rng(noise_seed if trial == 1 else [noise_seed, seed, trial])
        )
        self._std = sensor_noise_std_mm(rate_hz)
        self._noise = np.zeros(0)
        self._step = 0
        self._measured = False
        self.held: str = ''
        """Why the bed holds its last commands and answers none (``''``: it does not)."""

    @property
    def channels(self) -> int:
        """The number of actuators."""
        return int(self._c.shape[0])

    @property
    def step_index(self) -> int:
        """The step whose measurement comes next (or was just taken)."""
        return self._step

    def measure(self) -> BayMeasurement:
        """Sample the strokes at the start of this step, and the specimen's forces there.

        Raises:
            TestBedError: Measured twice in one step (the specimen's differences would count
                the step twice), or held.

        """
        if self.held:
            msg = f'held: {self.held}'
            raise TestBedError(msg)
        if self._measured:
            msg = f'step {self._step} was measured already: apply its command first'
            raise TestBedError(msg)
        clean = self._c @ self._state
        measured = clean + self._noise_at(self._step)
        x, theta = self.coupler.benchmark_to_frame(measured / 1000.0)
        forces = self._forces.step(float(x), float(theta))
        self._measured = True
        return BayMeasurement(
            strokes_mm=measured,
            clean_mm=clean,
            pose=(float(x), float(theta)),
            specimen=self._forces.pose,
            forces=forces,
        )

    def apply(self, command_mm: npt.ArrayLike) -> None:
        """Hold this step's commands (mm, one per actuator) over the step; the next step begins.

        Raises:
            TestBedError: A command before the step was measured, not one per actuator, not
                finite, or held.

        """
        if self.held:
            msg = f'held: {self.held}'
            raise TestBedError(msg)
        if not self._measured:
            msg = f'step {self._step}: a command before its measurement'
            raise TestBedError(msg)
        command = np.asarray(command_mm, dtype=float)
        if command.shape != (self.channels,):
            msg = f'a command per actuator expected ({self.channels}), got shape {command.shape}'
            raise TestBedError(msg)
        if not np.all(np.isfinite(command)):
            msg = f'step {self._step}: a command that is not finite ({command.tolist()})'
            raise TestBedError(msg)
        self._state = self._a @ self._state + self._b @ command
        self._step += 1
        self._measured = False

    def hold(self, reason: str) -> None:
        """Stop: the last commands stay held and no step is measured or commanded any more.

        The first reason is kept (:attr:`held`).
        """
        self.held = self.held or reason

    def _noise_at(self, step: int) -> float:
        if self._rng is None:
            return 0.0
        at = step % NOISE_BLOCK
        if at == 0 or self._noise.size == 0:
            self._noise = self._rng.standard_normal(NOISE_BLOCK) * self._std
        return float(self._noise[at])
