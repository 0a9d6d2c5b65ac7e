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
from rths_msgs_py.contract import ChannelSample
from rths_msgs_py.models.coupler import Coupler
from rths_msgs_py.models.marths_specimen import INTERFACE_JOINTS
from rths_substructure.dynamics.fe_structure import (
    FeModelError,
    FePart,
    FeStructure,
    NewmarkAverageAcceleration,
    load_fe_structure,
    rayleigh_coefficients,
)
from rths_substructure.dynamics.partitioned import ground_motion

__all__ = [
    'FLOOR_DOFS',
    'INTERFACE_DOFS',
    'INTERFACE_ORDER',
    'RECORDED_DOFS',
    'REFERENCE_PREFIX',
    'MarthsStep',
    'MarthsSubstructure',
    'benchmark_pose',
    'ideal_bay',
    'marths_ground_motion',
    'marths_numerical',
    'marths_reference',
    'marths_structure',
]

EQUATIONS = 29

INTERFACE_ORDER = ('x', 'theta', 'theta_2')
"""The order of the interface DOFs' restoring forces (the specimen's ``F_x, M_7, M_6``)."""

INTERFACE_DOFS = dict(zip(INTERFACE_ORDER, INTERFACE_JOINTS, strict=True))
"""The first floor's translation (equation 27), the controlled joint 7's rotation (21) and the
other top joint 6's (29); SAP2000's ``Ry`` is clockwise, the benchmark's rotation ``-Ry``."""

FLOOR_DOFS = {'x2': '9.Ux', 'theta2': '12.Ry', 'x3': '13.Ux', 'theta3': '16.Ry'}
"""The upper storeys' responses the criteria read (equations 26, 22, 13 and 3)."""


def marths_reference(config_dir: Path) -> FeStructure:
    """The reference structure, ``config_dir/marths/structure.yaml`` (:func:`marths_structure`).

    Raises:
        FeModelError: A structure file, matrix file or joint table that cannot be used.

    """
    return marths_structure(config_dir / 'marths' / 'structure.yaml')


def marths_structure(path: Path) -> FeStructure:
    """The reference structure a structure file describes (29 equations, SI).

    Raises:
        FeModelError: A structure file, matrix file or joint table that cannot be used, or a
            structure that is not the benchmark's 29 equations with its interface and storey
            DOFs (:data:`INTERFACE_DOFS`, :data:`FLOOR_DOFS`).

    """
    structure = load_fe_structure(path)
    if structure.size != EQUATIONS:
        msg = f'{path}: the reference has {structure.size} equations, not {EQUATIONS}'
        raise FeModelError(msg)
    for dof in (*INTERFACE_DOFS.values(), *FLOOR_DOFS.values()):
        if dof not in structure.labels:
            msg = f'{path}: joints: no DOF {dof!r} (the interface and the storeys are read there)'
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


def marths_ground_motion(
    path: Path, *, scale: float, rate_hz: float, duration_s: float = 0.0
) -> FloatArray:
    """A record's ground acceleration (m/s^2) at the loop rate, scaled, cut to ``duration_s``.

    ``duration_s`` 0: the whole record; otherwise its first ``duration_s`` (two steps at least).

    Raises:
        PartitionError: A record that cannot be read, or a bad scale or rate.

    """
    accel = ground_motion(path, scale=scale, rate_hz=rate_hz)
    if duration_s:
        accel = accel[: max(2, round(duration_s * rate_hz))]
    return accel


RECORDED_DOFS = (INTERFACE_DOFS['x'], INTERFACE_DOFS['theta'], *FLOOR_DOFS.values())
"""The DOFs a step records (:meth:`MarthsStep.record`): the interface's, then the storeys'."""
REFERENCE_PREFIX = 'reference.'
"""The reference structure's DOFs in a step's record are named ``reference.<DOF>``."""


def benchmark_pose(dofs: FloatArray) -> tuple[float, float]:
    """``(x mm, theta rad counter-clockwise)`` of the recorded DOFs (:data:`RECORDED_DOFS`)."""
    return 1000.0 * float(dofs[0]), -float(dofs[1])


@dataclass(frozen=True, kw_only=True)
class MarthsStep:
    """One step of the numerical substructure and the reference beside it.

    Attributes:
        target_mm: Each actuator's target stroke (mm): the interface pose through the coupler.
        numerical_dofs: The numerical substructure's displacements at :data:`RECORDED_DOFS`
            (SI, the reference's signs: ``Ry`` clockwise).
        reference_dofs: The reference structure's, likewise.

    """

    target_mm: FloatArray
    numerical_dofs: FloatArray
    reference_dofs: FloatArray

    @property
    def numerical(self) -> tuple[float, float]:
        """The numerical substructure's interface ``(x mm, theta rad counter-clockwise)``."""
        return benchmark_pose(self.numerical_dofs)

    @property
    def reference(self) -> tuple[float, float]:
        """The reference structure's, likewise."""
        return benchmark_pose(self.reference_dofs)

    @property
    def numerical_storeys(self) -> FloatArray:
        """The numerical substructure's upper storeys (:data:`FLOOR_DOFS`, SI, FE signs)."""
        return self.numerical_dofs[2:]

    @property
    def reference_storeys(self) -> FloatArray:
        """The reference's upper storeys, likewise."""
        return self.reference_dofs[2:]

    def record(self, step: int) -> ChannelSample:
        """The step's ``/rths/floors`` message: a joint per recorded DOF, numerical then reference.

        The joints are :data:`RECORDED_DOFS` and the same with :data:`REFERENCE_PREFIX`; the
        displacements in ``position`` (SI, the reference's signs).
        """
        return ChannelSample(
            step=step,
            names=(*RECORDED_DOFS, *(REFERENCE_PREFIX + dof for dof in RECORDED_DOFS)),
            position=(*self.numerical_dofs.tolist(), *self.reference_dofs.tolist()),
        )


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
        self._recorded = [numerical.index(dof) for dof in RECORDED_DOFS]
        self._reference_recorded = [reference.index(dof) for dof in RECORDED_DOFS]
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
            numerical_dofs=u[self._recorded],
            reference_dofs=r[self._reference_recorded],
        )
