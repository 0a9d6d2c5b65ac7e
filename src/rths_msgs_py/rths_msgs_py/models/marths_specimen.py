"""The maRTHS benchmark's "true" specimen: the physical bay whose forces close the loop.

The benchmark computes the restoring forces from a model that deliberately differs from the
ideal bay taken off the reference (the facts sheet's 2.7): five DOFs ``[X, theta_1, theta_2,
theta_3, theta_4]`` (the top joints' shared translation, the controlled joint 7's rotation,
joint 6's, and the two pinned bases'), Euler-Bernoulli columns 0.64135 m long (their inertia
0.7 times the section's) and the beam, axial deformation neglected; lumped masses times 1.1;
modal damping of 5 % in every mode, at natural frequencies rounded to 0.01 rad/s. Rotations are
counter-clockwise.

Each step (:meth:`BayForces.step`) the measured pose ``(x, theta)`` sets the two controlled
DOFs, the other three follow by static condensation (``G = -Koo^-1 Kot``), velocity and
acceleration are backward differences of that 5-vector (0 at the first step), and the forces
are ``f = K q + C q' + M q''``: ``f_1`` on the floor's translation, ``-f_2`` the moment on
joint 7, ``-f_3`` the moment on joint 6 (the finite-element model's rotations are clockwise).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rths_msgs_py.arrays import FloatArray

__all__ = ['BAY_SPECIMEN', 'INTERFACE_JOINTS', 'BayForces', 'BaySpecimen', 'bay_specimen']

INTERFACE_JOINTS = ('5.Ux', '7.Ry', '6.Ry')
"""The reference's DOFs the forces ``(f_1, -f_2, -f_3)`` act on, as its joint table names them:
the first floor's translation, joint 7's and joint 6's rotations (clockwise)."""


@dataclass(frozen=True, kw_only=True)
class BaySpecimen:
    """The specimen's matrices on ``[X, theta_1, theta_2, theta_3, theta_4]`` (SI).

    Attributes:
        stiffness: ``K5``.
        mass: ``M5`` (diagonal).
        damping: ``C5`` (modal).
        condensation: ``G``, 3 x 2: ``[theta_2, theta_3, theta_4] = G [X, theta_1]``.

    """

    stiffness: FloatArray
    mass: FloatArray
    damping: FloatArray
    condensation: FloatArray


def bay_specimen(
    *,
    column_length_m: float = 0.64135,
    beam_length_m: float = 0.762,
    column_inertia_m4: float = 2.520 * 0.0254**4 * 0.7,
    beam_inertia_m4: float = 4.21372e-7,
    column_area_m2: float = 1.670 * 0.0254**2,
    beam_area_m2: float = 7.56e-4,
    modulus_pa: float = 200e9,
    density_kg_m3: float = 7.85e3,
    mass_factor: float = 1.1,
    damping_ratio: float = 0.05,
) -> BaySpecimen:
    """The specimen model from its members (defaults: the benchmark's), as the facts sheet's 2.7."""
    lc, lb, e = column_length_m, beam_length_m, modulus_pa
    shear = 12 * e * column_inertia_m4 / lc**3
    moment = 6 * e * column_inertia_m4 / lc**2
    near_c, far_c = 4 * e * column_inertia_m4 / lc, 2 * e * column_inertia_m4 / lc
    near_b, far_b = 4 * e * beam_inertia_m4 / lb, 2 * e * beam_inertia_m4 / lb
    # X; theta_1 (top right, joint 7) with the right column's base theta_4; theta_2 (top left,
    # joint 6) with the left column's base theta_3; the beam between theta_1 and theta_2
    stiffness = np.array(
        [
            [2 * shear, moment, moment, moment, moment],
            [moment, near_c + near_b, far_b, 0.0, far_c],
            [moment, far_b, near_c + near_b, far_c, 0.0],
            [moment, 0.0, far_c, near_c, 0.0],
            [moment, far_c, 0.0, 0.0, near_c],
        ]
    )
    mass_b = density_kg_m3 * beam_area_m2 * lb
    mass_c = density_kg_m3 * column_area_m2 * lc
    translation = (mass_b + 2 * mass_c) / 2 * mass_factor
    top = (mass_b / 2 * lb**2 + mass_c / 2 * lc**2) / 3 * mass_factor
    base = mass_c / 2 * lc**2 / 3 * mass_factor
    mass = np.diag([translation, top, top, base, base])
    damping = _modal_damping(mass, stiffness, damping_ratio)
    condensation = -np.linalg.solve(stiffness[2:, 2:], stiffness[2:, :2])
    return BaySpecimen(stiffness=stiffness, mass=mass, damping=damping, condensation=condensation)


def _modal_damping(mass: FloatArray, stiffness: FloatArray, ratio: float) -> FloatArray:
    """``sum_i M (2 zeta w_i phi_i phi_i^T / m_i) M``, the ``w_i`` rounded to 0.01 rad/s."""
    values, vectors = np.linalg.eig(np.linalg.solve(mass, stiffness))
    order = np.argsort(values.real)
    omegas = np.round(np.sqrt(values.real[order]), 2)
    damping = np.zeros_like(mass)
    for omega, phi in zip(omegas, vectors.real[:, order].T, strict=True):
        modal_mass = float(phi @ mass @ phi)
        damping += mass @ np.outer(phi, phi) @ mass * (2 * ratio * omega / modal_mass)
    return damping


BAY_SPECIMEN = bay_specimen()
"""The benchmark's specimen."""


class BayForces:
    """The specimen's restoring forces from the measured pose, one step at a time.

    Raises:
        ValueError: A rate that is not a positive number.

    """

    def __init__(self, specimen: BaySpecimen = BAY_SPECIMEN, *, rate_hz: float) -> None:
        if not math.isfinite(rate_hz) or rate_hz <= 0:
            msg = f'rate_hz: must be a positive number, got {rate_hz!r}'
            raise ValueError(msg)
        self._specimen = specimen
        self._dt = 1.0 / rate_hz
        self._q: FloatArray | None = None
        self._velocity = np.zeros(5)

    def step(self, x_m: float, theta_rad: float) -> tuple[float, float, float]:
        """``(F_x, M_joint7, M_joint6)`` for the pose measured now (N, N m; the FE model's signs).

        The first call's velocity and acceleration are 0; later ones backward differences.
        """
        s = self._specimen
        controlled = np.array([x_m, theta_rad])
        q = np.concatenate([controlled, s.condensation @ controlled])
        if self._q is None:
            velocity = np.zeros(5)
            acceleration = np.zeros(5)
        else:
            velocity = (q - self._q) / self._dt
            acceleration = (velocity - self._velocity) / self._dt
        self._q, self._velocity = q, velocity
        f = s.stiffness @ q + s.damping @ velocity + s.mass @ acceleration
        return float(f[0]), float(-f[1]), float(-f[2])

    @property
    def pose(self) -> tuple[float, float, float]:
        """The last step's ``(X, theta_1, theta_2)`` (m, rad counter-clockwise; 0 before one)."""
        if self._q is None:
            return 0.0, 0.0, 0.0
        return float(self._q[0]), float(self._q[1]), float(self._q[2])
