"""The maRTHS benchmark's frame: the reference structure, the physical bay and the partition.

The reference is a 3-storey, 3-bay steel moment frame, 29 equations from its SAP2000 export,
as ``config/marths/structure.yaml`` describes it (``K`` and lumped ``M`` as CSV, the joint
table, Rayleigh damping of 5 % at 13.493 and 165.125 rad/s, the package's modal periods, the
ground moving the three floor translations;
:func:`~rths_substructure.dynamics.fe_structure.load_fe_structure`).

The first storey's middle bay is tested physically: its ideal model (two S3x5.7 columns
pinned at the base and the beam between them, condensed to the first floor's translation and
the two top joints' rotations) is taken off the reference for the numerical
substructure; as in the benchmark, only its translational mass is taken off (the reference has
no rotational mass). The coupler acts on joint 7: the interface is the first floor's
translation and joint 7's rotation, with joint 6's rotation closed by the specimen's moment too
(``config/marths/SOURCE.md``; the facts sheet's sections 2.1-2.6).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.models.coupler import Coupler
from rths_substructure.dynamics.fe_structure import (
    FeModelError,
    FePart,
    FeStructure,
    NewmarkAverageAcceleration,
    load_fe_structure,
    rayleigh_coefficients,
)

__all__ = [
    'FLOOR_DOFS',
    'INTERFACE_DOFS',
    'INTERFACE_ORDER',
    'MarthsStep',
    'MarthsSubstructure',
    'ideal_bay',
    'marths_numerical',
    'marths_reference',
]

EQUATIONS = 29

INTERFACE_DOFS = {'x': '5.Ux', 'theta': '7.Ry', 'theta_2': '6.Ry'}
"""The first floor's translation (equation 27), the controlled joint 7's rotation (21) and the
other top joint 6's (29); SAP2000's ``Ry`` is clockwise, the benchmark's rotation ``-Ry``."""

INTERFACE_ORDER = ('x', 'theta', 'theta_2')
"""The order of the interface DOFs' restoring forces (the specimen's ``F_x, M_7, M_6``)."""

FLOOR_DOFS = {'x2': '9.Ux', 'theta2': '12.Ry', 'x3': '13.Ux', 'theta3': '16.Ry'}
"""The upper storeys' responses the criteria read (equations 26, 22, 13 and 3)."""


def marths_reference(config_dir: Path) -> FeStructure:
    """The reference structure, ``config_dir/marths/structure.yaml`` (29 equations, SI).

    Raises:
        FeModelError: A structure file, matrix file or joint table that cannot be used.

    """
    structure = load_fe_structure(config_dir / 'marths' / 'structure.yaml')
    if structure.size != EQUATIONS:
        msg = f'{config_dir / "marths"}: the reference has {structure.size} equations, not 29'
        raise FeModelError(msg)
    return structure


def ideal_bay() -> FePart:
    """The physical bay's ideal model on ``(x, theta_6, theta_7)`` (the facts sheet's 2.5).

    Columns 0.635 m long with pinned bases and the 0.762 m beam, E = 200 GPa; masses with the
    package's density of 785e3 kg/m^3 as written; Rayleigh damping of 5 % at the model's
    lowest and highest natural frequencies.
    """
    inch = 0.0254
    length_b, length_c, modulus, rho = 0.762, 0.635, 200e9, 785e3
    inertia_c, inertia_b = 2.520 * inch**4, 0.6132 * inch**4
    area_c, area_b = 1.670 * inch**2, 0.947 * inch**2
    mass_b, mass_c = rho * area_b * length_b, rho * area_c * length_c
    translation = mass_b + mass_c
    rotation = (mass_b / 2) * length_b**2 / 12 + (mass_c / 2) * length_c**2 / 12
    mass = np.diag([translation, rotation, rotation])
    column_shear = 3 * modulus * inertia_c / length_c**3
    column_moment = 3 * modulus * inertia_c / length_c**2
    rotational = 3 * modulus * inertia_c / length_c + 4 * modulus * inertia_b / length_b
    coupling = 2 * modulus * inertia_b / length_b
    stiffness = np.array(
        [
            [2 * column_shear, -column_moment, -column_moment],
            [-column_moment, rotational, -coupling],
            [-column_moment, -coupling, rotational],
        ]
    )
    omegas = np.sqrt(np.linalg.eigvals(np.linalg.solve(mass, stiffness)).real)
    a_m, a_k = rayleigh_coefficients(
        omega_i=float(np.min(omegas)), omega_j=float(np.max(omegas)), zeta=0.05
    )
    return FePart(
        dofs=(INTERFACE_DOFS['x'], INTERFACE_DOFS['theta_2'], INTERFACE_DOFS['theta']),
        mass=mass,
        stiffness=stiffness,
        damping=a_m * mass + a_k * stiffness,
    )


def marths_numerical(reference: FeStructure) -> FeStructure:
    """The numerical substructure: the reference less the ideal bay (its translational mass)."""
    return reference.less(ideal_bay(), mass_dofs=(INTERFACE_DOFS['x'],))


@dataclass(frozen=True, kw_only=True)
class MarthsStep:
    """One step of the numerical substructure and the reference beside it.

    Attributes:
        target_mm: Each actuator's target stroke (mm): the interface pose through the coupler.
        numerical: The numerical substructure's interface ``(x mm, theta rad)``, the rotation
            counter-clockwise (the benchmark's).
        reference: The reference structure's, likewise.
        numerical_storeys: Its upper storeys' responses (:data:`FLOOR_DOFS`, SI, FE signs).
        reference_storeys: The reference's.

    """

    target_mm: FloatArray
    numerical: tuple[float, float]
    reference: tuple[float, float]
    numerical_storeys: FloatArray
    reference_storeys: FloatArray


class MarthsSubstructure:
    """The benchmark's numerical substructure, stepped by the specimen's measured forces.

    Each step closes the Newmark step of the numerical substructure under the step's ground
    acceleration with the restoring forces on :data:`INTERFACE_DOFS`, turns its interface pose
    into the actuators' targets through the coupler (exact kinematics), and steps the reference
    structure beside it under the ground motion alone (for J5-J10).

    Args:
        reference: The reference structure (:func:`marths_reference`).
        coupler: The experimental setup.
        ground_accel: The ground acceleration of every step (m/s^2).
        rate_hz: The loop rate.

    """

    def __init__(
        self,
        *,
        reference: FeStructure,
        coupler: Coupler,
        ground_accel: FloatArray,
        rate_hz: float,
    ) -> None:
        numerical = marths_numerical(reference)
        self._numerical = NewmarkAverageAcceleration(numerical, rate_hz=rate_hz)
        self._reference = NewmarkAverageAcceleration(reference, rate_hz=rate_hz)
        self._coupler = coupler
        self._accel = np.asarray(ground_accel, dtype=float)
        self._interface = [numerical.index(INTERFACE_DOFS[k]) for k in INTERFACE_ORDER]
        self._storeys = [numerical.index(FLOOR_DOFS[k]) for k in FLOOR_DOFS]
        self._force = np.zeros(numerical.size)
        self._step = 0

    @property
    def steps(self) -> int:
        """The number of steps (the ground motion's samples)."""
        return int(self._accel.size)

    def step(self, forces: tuple[float, float, float]) -> MarthsStep:
        """Advance one step with the restoring forces on ``x``, ``theta``, ``theta_2`` (FE signs).

        Raises:
            IndexError: Past the ground motion's last step.

        """
        accel = float(self._accel[self._step])
        x, theta, theta_2 = self._interface
        self._force[x], self._force[theta], self._force[theta_2] = forces
        u = self._numerical.step(accel, self._force)
        target = 1000.0 * self._coupler.to_actuators(u[x], -u[theta])
        r = self._reference.step(accel)
        self._step += 1
        return MarthsStep(
            target_mm=target,
            numerical=(1000.0 * u[x], -u[theta]),
            reference=(1000.0 * r[x], -r[theta]),
            numerical_storeys=u[self._storeys],
            reference_storeys=r[self._storeys],
        )
