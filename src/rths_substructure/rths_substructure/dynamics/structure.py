"""RTHS of a partitioned frame: the numerical substructure, the reference and the exact solution.

Each loop step ``k`` the :class:`NumericalSubstructure` gives the interface displacement to
impose (``d_k``), receives the measured restoring force ``r_k`` of the experimental
substructure, closes step ``k`` and predicts ``d_{k+1}``
(:mod:`rths_substructure.dynamics.integrators`).
The test bed's earthquake force ``-m_bed a_g`` is applied numerically at the interface (the test
bed stands on the laboratory floor, so its measured force holds only its relative motion).

The reference (Eq. 19's ``d^s``) is the same frame with the test bed as a numerical spring-mass,
integrated by the same scheme at the same step: the same loop with a perfect transfer system
(measured = commanded) and no compensator, so the RTHS error isolates the actuator and the
compensator. The test bed's force ``k x + c v + m a`` is taken from the interface motion as the
load cell sees it (:class:`rths_actuator_sim.simulator.Specimen`), i.e. its inertia enters
explicitly. :func:`exact_reference` solves the monolithic frame (test bed in ``M`` and ``K``)
exactly for a piecewise-linear ground acceleration; it measures what the integrator and the
explicit inertia cost, which is far below the RTHS errors.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.linalg import expm

from rths_actuator_sim.limits import ActuatorLimits, Trip
from rths_actuator_sim.simulator import ActuatorSimulator
from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.models.plants import IDEAL, discretise
from rths_msgs_py.models.specimen import Specimen
from rths_substructure.dynamics.frame import PartitionedFrame, StructuralModel
from rths_substructure.dynamics.ground_motion import GroundMotion
from rths_substructure.dynamics.integrators import (
    ChenRicles,
    EquationOfMotion,
    IntegrationError,
    LinearStep,
    NewmarkOperatorSplitting,
    make_integrator,
)
from rths_substructure.dynamics.signals import occupied_band

REFERENCE_LIMITS = ActuatorLimits(stroke_m=1e9, force_n=1e18, velocity_m_s=1e18)
"""A perfect transfer system has no interlock."""


class LoopSetup:
    """What a structure-mode test steps: an equation of motion, its ground motion, its test bed.

    The numerical substructure and the reference are the same for any source of the equation
    (a frame file, :class:`StructureSetup`; an OpenSees model,
    :class:`~rths_substructure.dynamics.opensees_setup.OpenSeesSetup`).
    """

    ground: GroundMotion
    integrator: str

    @property
    def rate_hz(self) -> float:
        """The loop rate."""
        return self.ground.rate_hz

    @property
    def steps(self) -> int:
        """Loop steps (one per ground-motion sample)."""
        return self.ground.steps

    @property
    def test_bed(self) -> Specimen:
        """The test bed standing in for the experimental member."""
        raise NotImplementedError

    def equation(self) -> EquationOfMotion:
        """The numerical substructure's equation of motion."""
        raise NotImplementedError

    def substructure(self) -> NumericalSubstructure:
        """A fresh numerical substructure at rest."""
        return NumericalSubstructure(self)

    def reference(self, *, whole_record: bool = True) -> ReferenceResponse:
        """The reference: the same loop with a perfect transfer system and no compensator.

        Perfect: the displacement of step ``k`` is the desired of step ``k`` and the integrator
        closes step ``k`` with its force, in either sampling convention. With ``whole_record``
        a linear loop (rths's integrator, a linear test bed of fixed stiffness) is simulated as
        one linear recurrence after its first step, the same numbers as stepping it to
        round-off; otherwise, and for a loop that is not linear, step by step. The response
        says which (:attr:`ReferenceResponse.simulation`).
        """
        perfect = ActuatorSimulator(
            plant=discretise(IDEAL, rate_hz=self.rate_hz),
            specimen=self.test_bed,
            limits=REFERENCE_LIMITS,
            sampling='end_of_hold',
        )
        sub = self.substructure()
        why = perfect.why_stepped(self.steps)
        if not isinstance(sub, NumericalSubstructure):
            why = 'OpenSees steps the numerical substructure'
        elif self.steps < 2:
            why = 'a record of fewer than two steps'
        displacement = np.empty(self.steps)
        force = np.empty(self.steps)
        if not whole_record or why:
            for k in range(self.steps):
                m = perfect.step(sub.desired())
                if isinstance(m, Trip):  # only a command that is not finite trips it
                    msg = f'the reference loop stopped at step {k}: {m.reason}'
                    raise IntegrationError(msg)
                displacement[k], force[k] = m.displacement, m.force
                sub.advance(m.force)
            how = f'stepped ({why or "asked"})'
            return ReferenceResponse(
                displacement=displacement, force=force, rate_hz=self.rate_hz, simulation=how
            )
        assert isinstance(sub, NumericalSubstructure)
        taps = _impulse_response(perfect)
        x = sub.desired()  # step 0 stepped: Newmark's first step is not the map of the others
        m = perfect.step(x)
        if isinstance(m, Trip):
            msg = f'the reference loop stopped at step 0: {m.reason}'
            raise IntegrationError(msg)
        displacement[0], force[0] = m.displacement, m.force
        sub.advance(m.force)
        rest = _linear_loop(sub.linear_step(), taps, start=sub.state(), first=x)
        ground = self.ground.acceleration
        with np.errstate(over='ignore', invalid='ignore'):
            states = rest.run(ground[1:])  # states[j] is step j + 1's
            displacement[1:], force[1:] = rest.outputs @ states.T
        # the step the stepped loop stops at: the first whose state or acceleration is not finite
        broken = ~np.isfinite(states).all(axis=1) | ~np.isfinite(ground[1:])
        if broken.any():
            msg = (
                f'the numerical substructure became non-finite at step {int(np.argmax(broken)) + 1}'
            )
            raise IntegrationError(msg)
        return ReferenceResponse(
            displacement=displacement,
            force=force,
            rate_hz=self.rate_hz,
            simulation='whole record (a linear loop)',
        )


PROBE_STEPS = 16
"""Steps of the perfect transfer system's impulse response probed (its response is shorter)."""
PROBE_M = 2.0**-20
"""The probe's command: within the velocity limit, and a power of two (its scaling is exact)."""


def _impulse_response(perfect: ActuatorSimulator) -> FloatArray:
    """``(2, taps)``: the perfect transfer system's displacement and force per unit command.

    Probed on a copy at rest: a linear test bed seen through an ideal actuator is a short FIR
    (the force's velocity and acceleration are backward differences of the displacement).
    """
    probe = copy.deepcopy(perfect)
    series = probe.run(np.r_[PROBE_M, np.zeros(PROBE_STEPS - 1)])
    if series.trip is not None:  # pragma: no cover - the probe is far inside the limits
        msg = f'the perfect transfer system tripped on its probe: {series.trip.reason}'
        raise IntegrationError(msg)
    response = np.vstack([series.displacement, series.force]) / PROBE_M
    taps = int(np.flatnonzero(np.any(response != 0.0, axis=0))[-1]) + 1
    if taps > PROBE_STEPS // 2:  # pragma: no cover - an ideal actuator's response is 3 long
        msg = f'the perfect transfer system responds for {taps} steps or more'
        raise IntegrationError(msg)
    return response[:, :taps]


@dataclass(frozen=True, kw_only=True)
class _LinearLoop:
    """``w_{k+1} = transition w_k + ground a_g(k)``; (displacement, force) ``= outputs w_k``."""

    transition: FloatArray
    ground: FloatArray
    outputs: FloatArray
    start: FloatArray

    def run(self, ground_acc: FloatArray) -> FloatArray:
        """The state of every step, ``(steps, size)``."""
        out = np.empty((ground_acc.size, self.start.size))
        w = self.start
        transition, ground = self.transition, self.ground
        for k, a_g in enumerate(ground_acc.tolist()):
            out[k] = w
            w = transition @ w + ground * a_g
        return out


def _linear_loop(
    step: LinearStep, taps: FloatArray, *, start: FloatArray, first: float
) -> _LinearLoop:
    """The integrator closed through the transfer system's FIR, from step 1 on.

    The state is the integrator's ``z`` and the imposed displacements of the last
    ``taps - 1`` steps (``first``, the step-0 one, and rest).
    """
    size, history = step.state.shape[0], taps.shape[1] - 1
    c = step.interface
    # the imposed displacement of the step and of the ones before it, from the state
    imposed = np.zeros((taps.shape[1], size + history))
    imposed[0, :size] = c
    imposed[1:, size:] = np.eye(history)
    outputs = taps @ imposed  # (displacement, force)
    transition = np.zeros((size + history, size + history))
    transition[:size, :] = np.outer(step.restoring, outputs[1])
    transition[:size, :size] += step.state
    if history:
        transition[size, :size] = c
        transition[size + 1 :, size:-1] = np.eye(history - 1)
    ground = np.r_[step.ground, np.zeros(history)]
    begin = np.r_[start, first, np.zeros(max(history - 1, 0))][: size + history]
    return _LinearLoop(transition=transition, ground=ground, outputs=outputs, start=begin)


@dataclass(frozen=True, kw_only=True)
class StructureSetup(LoopSetup):
    """Everything a structure-mode test of a frame file needs.

    Attributes:
        frame: The partitioned frame.
        ground: The ground motion at the loop rate.
        integrator: ``cr`` or ``newmark``.

    """

    frame: PartitionedFrame
    ground: GroundMotion
    integrator: str = 'cr'

    @property
    def test_bed(self) -> Specimen:
        """The test bed standing in for the experimental member."""
        return self.frame.frame.test_bed

    def equation(self) -> EquationOfMotion:
        """The numerical substructure's equation of motion."""
        model = self.frame.numerical
        return EquationOfMotion(
            mass=model.mass,
            damping=model.damping,
            stiffness=model.stiffness,
            influence=model.influence,
            interface=model.interface,
            interface_stiffness=self.test_bed.stiffness_n_per_m,
            interface_ground_mass=self.test_bed.mass_kg,
        )

    def exact_reference(self) -> FloatArray:
        """The interface displacement of the monolithic reference frame, solved exactly.

        ``x' = A x + B a_g`` with ``a_g`` linear between samples (first-order hold); the
        test bed's mass and stiffness are in the frame's ``M`` and ``K``.
        """
        return exact_interface_response(
            self.frame.reference, self.ground.acceleration, rate_hz=self.rate_hz
        )

    def describe(self) -> dict[str, Any]:
        """The structure's description for the run's record."""
        summary = self.frame.summary()
        return {
            'frame_file': str(self.frame.frame.path),
            'integrator': self.integrator,
            'interface': self.frame.numerical.labels[self.frame.numerical.interface],
            'frequencies_hz': summary['whole']['frequencies_hz'][:2],
            'reference_frequencies_hz': summary['reference']['frequencies_hz'][:2],
            'slab_mass_kg': summary['slab_mass_kg'],
            'ground': self.ground.description,
        }


@dataclass(frozen=True, kw_only=True)
class ReferenceResponse:
    """The reference's interface displacement (m) and test-bed force (N), per step."""

    displacement: FloatArray
    force: FloatArray
    rate_hz: float
    simulation: str = ''
    """How it was simulated: as a whole record, or stepped and why."""

    def band_hz(self) -> tuple[float, float]:
        """The band holding 99 % of the interface displacement's power (for Eq. 17)."""
        return occupied_band(self.displacement, self.rate_hz)


class NumericalSubstructure:
    """The numerical substructure stepped by the loop: desired displacement out, force in."""

    def __init__(self, setup: LoopSetup) -> None:
        self.setup = setup
        self._ground = setup.ground.acceleration
        self._integrator: ChenRicles | NewmarkOperatorSplitting = make_integrator(
            setup.integrator, setup.equation(), dt=1.0 / setup.rate_hz
        )

    @property
    def step(self) -> int:
        """The step whose force is awaited."""
        return self._integrator.step

    @property
    def steps(self) -> int:
        """Steps of the test."""
        return self.setup.steps

    @property
    def rate_hz(self) -> float:
        """The loop rate."""
        return self.setup.rate_hz

    def desired(self) -> float:
        """The interface displacement to impose at the current step (m)."""
        return self._integrator.interface_displacement()

    def state(self) -> FloatArray:
        """The integrator's state (:meth:`ChenRicles.state`)."""
        return self._integrator.state()

    def linear_step(self) -> LinearStep:
        """The integrator's step from the current one on as a linear map."""
        return self._integrator.linear_step()

    def advance(self, force: float) -> float:
        """Close the current step with its measured force; return the next step's displacement.

        Raises:
            IntegrationError: The state became non-finite.

        """
        k = self._integrator.step
        self._integrator.complete(ground_acc=float(self._ground[k]), restoring=force)
        return self._integrator.interface_displacement()


def exact_interface_response(
    model: StructuralModel, ground_acc: FloatArray, *, rate_hz: float
) -> FloatArray:
    """Interface displacement of ``M a + C v + K d = -M iota a_g``, solved exactly.

    Exact for a ground acceleration linear between samples (first-order-hold discretisation
    of the state-space form).
    """
    n = model.size
    m_inv = np.linalg.inv(model.mass)
    a = np.zeros((2 * n, 2 * n))
    a[:n, n:] = np.eye(n)
    a[n:, :n] = -m_inv @ model.stiffness
    a[n:, n:] = -m_inv @ model.damping
    b = np.zeros(2 * n)
    b[n:] = -model.influence  # M^-1 (-M iota)
    h = 1.0 / rate_hz
    # exp of [[A h, B h, 0], [0, 0, I], [0, 0, 0]] gives Phi, Gamma_0 and Gamma_1 of the FOH
    big = np.zeros((2 * n + 2, 2 * n + 2))
    big[: 2 * n, : 2 * n] = a * h
    big[: 2 * n, 2 * n] = b * h
    big[2 * n, 2 * n + 1] = 1.0
    e = expm(big)
    phi, g0, g1 = e[: 2 * n, : 2 * n], e[: 2 * n, 2 * n], e[: 2 * n, 2 * n + 1]
    x = np.zeros(2 * n)
    out = np.empty(ground_acc.size)
    i = model.interface
    out[0] = 0.0
    for k in range(ground_acc.size - 1):
        u0, u1 = ground_acc[k], ground_acc[k + 1]
        x = phi @ x + g0 * u0 + g1 * (u1 - u0)
        out[k + 1] = x[i]
    return out
