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

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.linalg import expm

from rths_actuator_sim.limits import ActuatorLimits
from rths_actuator_sim.simulator import ActuatorSimulator
from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.models.plants import IDEAL, discretise
from rths_msgs_py.models.specimen import Specimen
from rths_substructure.dynamics.frame import PartitionedFrame, StructuralModel
from rths_substructure.dynamics.ground_motion import GroundMotion
from rths_substructure.dynamics.integrators import (
    ChenRicles,
    EquationOfMotion,
    NewmarkOperatorSplitting,
    make_integrator,
)
from rths_substructure.dynamics.signals import occupied_band

REFERENCE_LIMITS = ActuatorLimits(stroke_m=1e9, force_n=1e18)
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

    def reference(self) -> ReferenceResponse:
        """The reference: the same loop with a perfect transfer system and no compensator.

        Perfect: the displacement of step ``k`` is the desired of step ``k`` and the integrator
        closes step ``k`` with its force, in either sampling convention.
        """
        perfect = ActuatorSimulator(
            plant=discretise(IDEAL, rate_hz=self.rate_hz),
            specimen=self.test_bed,
            limits=REFERENCE_LIMITS,
            sampling='end_of_hold',
        )
        sub = self.substructure()
        displacement = np.empty(self.steps)
        force = np.empty(self.steps)
        for k in range(self.steps):
            x = sub.desired()
            m = perfect.step(x)
            displacement[k], force[k] = m.displacement, m.force  # type: ignore[union-attr]
            sub.advance(m.force)  # type: ignore[union-attr]
        return ReferenceResponse(displacement=displacement, force=force, rate_hz=self.rate_hz)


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
