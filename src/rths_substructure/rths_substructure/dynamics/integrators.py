"""Direct integration for RTHS: the Chen-Ricles algorithm and Newmark average acceleration.

Both integrate ``M a + C v + K d + r = f`` where ``r`` is a restoring force that is measured
(the experimental substructure's, at the interface DOF) rather than computed, and both give the
displacement of step ``k + 1`` *before* step ``k + 1``'s force is measured, so the loop adds no
step of latency:

* :class:`ChenRicles` (CR; Chen and Ricles 2008, explicit and unconditionally stable for
  linear and softening systems): ``v_{k+1} = v_k + dt alpha_1 a_k``,
  ``d_{k+1} = d_k + dt v_k + dt^2 alpha_2 a_k``, ``alpha_1 = alpha_2 = 4 (4 M + 2 dt C +
  dt^2 K_0)^-1 M``, then ``a_{k+1}`` from equilibrium with the measured force.
* :class:`NewmarkOperatorSplitting` (Newmark average acceleration, beta = 1/4, gamma = 1/2, in
  the operator-splitting form of Nakashima et al. for RTHS): the explicit predictor
  ``d~ = d_k + dt v_k + dt^2/4 a_k`` is imposed and measured, and the implicit correction uses
  the initial stiffness ``K_0`` for the rest. For a linear system whose ``K_0`` is exact it is
  the implicit Newmark method.

``K_0`` is the numerical stiffness plus the experimental substructure's estimated stiffness at
the interface. Each step is a matrix-vector product and one solve with a factor computed once.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.linalg import get_lapack_funcs, lu_factor

from rths_msgs_py.arrays import FloatArray, all_finite
from rths_msgs_py.errors import RthsError

INTEGRATORS = ('cr', 'newmark')


class IntegrationError(RthsError, ArithmeticError):
    """The integration became unstable (a non-finite state)."""


@dataclass(frozen=True, kw_only=True)
class EquationOfMotion:
    """``M a + C v + K d + e r = -M iota a_g - extra a_g`` (SI).

    Attributes:
        mass: ``M``.
        damping: ``C``.
        stiffness: ``K`` of the numerical part.
        influence: ``iota``, 1 on the DOFs that move with the ground.
        interface: DOF where the measured force ``r`` acts (``e`` is its unit vector), or -1.
        interface_stiffness: Estimate of the measured part's stiffness, for ``K_0``.
        interface_ground_mass: Mass of the measured part moved by the ground (its earthquake
            force ``-m a_g`` acts at the interface; its relative inertia is in ``r``).

    """

    mass: FloatArray
    damping: FloatArray
    stiffness: FloatArray
    influence: FloatArray
    interface: int = -1
    interface_stiffness: float = 0.0
    interface_ground_mass: float = 0.0

    @property
    def size(self) -> int:
        """Number of DOFs."""
        return int(self.mass.shape[0])

    def initial_stiffness(self) -> FloatArray:
        """``K_0``: ``K`` with the interface's estimated stiffness added."""
        k0 = self.stiffness.copy()
        if self.interface >= 0:
            k0[self.interface, self.interface] += self.interface_stiffness
        return k0

    def ground_load(self) -> FloatArray:
        """The load per unit ground acceleration: ``-(M iota + e m_exp)``."""
        load = -(self.mass @ self.influence)
        if self.interface >= 0:
            load[self.interface] -= self.interface_ground_mass
        return load


@dataclass(frozen=True, kw_only=True)
class LinearStep:
    """An integrator's step as a linear map of its state ``z`` (``(d, v)`` or the predictor's).

    ``z_{k+1} = state z_k + ground a_g(k) + restoring r_k`` and the imposed interface
    displacement ``x_k = interface . z_k``: the step's own arithmetic applied to unit vectors.
    """

    state: FloatArray
    ground: FloatArray
    restoring: FloatArray
    interface: FloatArray


def _lu_solver(matrix: FloatArray) -> Callable[[FloatArray], FloatArray]:
    """``x = matrix^-1 b`` by the matrix's LU factors, for once per loop step.

    LAPACK's ``getrs`` on the factors of ``scipy.linalg.lu_factor``: the numbers of
    ``scipy.linalg.lu_solve`` without its per-call checks, which cost more than the solve.
    """
    lu, piv = lu_factor(matrix)
    (getrs,) = get_lapack_funcs(('getrs',), (lu,))

    def solve(b: FloatArray) -> FloatArray:
        x, info = getrs(lu, piv, b)
        if info != 0:  # pragma: no cover - only for illegal arguments (a singular matrix
            # gives a non-finite state, which the integrator's check reports)
            msg = f'LAPACK getrs failed (info {info})'
            raise IntegrationError(msg)
        return x

    return solve


class _Integrator:
    """State ``(d, v, a)`` and the interface bookkeeping shared by both schemes."""

    def __init__(self, equation: EquationOfMotion, *, dt: float) -> None:
        self.equation = equation
        self.dt = dt
        n = equation.size
        self.d, self.v, self.a = np.zeros(n), np.zeros(n), np.zeros(n)
        self.completed = np.zeros(n)
        """Displacement of the step last completed (the corrected one for Newmark)."""
        self._load = equation.ground_load()
        self._mass_solve = _lu_solver(equation.mass)
        self._k, self._c = equation.stiffness, equation.damping
        self.step = 0

    def _rhs(self, ground_acc: float, restoring: float, d: FloatArray, v: FloatArray) -> FloatArray:
        rhs = self._load * ground_acc - self._c @ v - self._k @ d
        if self.equation.interface >= 0:
            rhs[self.equation.interface] -= restoring
        return rhs

    def _check(self) -> None:
        if not (all_finite(self.d) and all_finite(self.a)):
            msg = f'the numerical substructure became non-finite at step {self.step}'
            raise IntegrationError(msg)

    def interface_displacement(self) -> float:
        """The displacement to impose at the interface for the current step."""
        i = self.equation.interface
        return float(self.command_state()[i]) if i >= 0 else 0.0

    def command_state(self) -> FloatArray:
        """The displacement vector the current step imposes."""
        return self.d

    def state(self) -> FloatArray:
        """The state the next steps depend on: ``(d, v)``."""
        return np.r_[self.d, self.v]

    def _set_state(self, z: FloatArray) -> None:
        n = self.equation.size
        self.d, self.v = z[:n].copy(), z[n:].copy()

    def complete(self, *, ground_acc: float, restoring: float) -> None:
        """Close step k with its measured interface force, then predict step k + 1."""
        raise NotImplementedError

    def linear_step(self) -> LinearStep:
        """The map of the steps from the current one on, probed on a copy of the integrator."""
        probe = copy.deepcopy(self)
        size = self.state().size

        def after(z: FloatArray, ground_acc: float, restoring: float) -> FloatArray:
            probe._set_state(z)
            probe.complete(ground_acc=ground_acc, restoring=restoring)
            return probe.state()

        unit = np.eye(size)
        zero = np.zeros(size)
        interface = np.empty(size)
        for j in range(size):
            probe._set_state(unit[j])
            interface[j] = probe.interface_displacement()
        return LinearStep(
            state=np.column_stack([after(unit[j], 0.0, 0.0) for j in range(size)]),
            ground=after(zero, 1.0, 0.0),
            restoring=after(zero, 0.0, 1.0),
            interface=interface,
        )


class ChenRicles(_Integrator):
    """The CR algorithm (explicit displacement and velocity, acceleration from equilibrium)."""

    def __init__(self, equation: EquationOfMotion, *, dt: float) -> None:
        super().__init__(equation, dt=dt)
        k0 = equation.initial_stiffness()
        lhs = 4 * equation.mass + 2 * dt * equation.damping + dt**2 * k0
        self._alpha = 4 * np.linalg.solve(lhs, equation.mass)  # alpha_1 = alpha_2

    def complete(self, *, ground_acc: float, restoring: float) -> None:
        """Close step k with its measured interface force, then predict step k + 1."""
        self.a = self._mass_solve(self._rhs(ground_acc, restoring, self.d, self.v))
        self._check()
        self.completed = self.d
        alpha_a = self._alpha @ self.a
        self.d = self.d + self.dt * self.v + self.dt**2 * alpha_a
        self.v = self.v + self.dt * alpha_a
        self.step += 1


class NewmarkOperatorSplitting(_Integrator):
    """Newmark average acceleration in operator-splitting form (predictor imposed)."""

    beta = 0.25
    gamma = 0.5

    def __init__(self, equation: EquationOfMotion, *, dt: float) -> None:
        super().__init__(equation, dt=dt)
        k0 = equation.initial_stiffness()
        self._k0_interface = equation.interface_stiffness
        lhs = equation.mass + self.gamma * dt * equation.damping + self.beta * dt**2 * k0
        self._lhs_solve = _lu_solver(lhs)
        self._d_pred, self._v_pred = self.d.copy(), self.v.copy()
        self._started = False

    def command_state(self) -> FloatArray:
        """The predictor ``d~`` is what is imposed and measured."""
        return self._d_pred

    def state(self) -> FloatArray:
        """The state the next steps depend on: the predictor ``(d~, v~)``."""
        return np.r_[self._d_pred, self._v_pred]

    def _set_state(self, z: FloatArray) -> None:
        n = self.equation.size
        self._d_pred, self._v_pred = z[:n].copy(), z[n:].copy()

    def linear_step(self) -> LinearStep:
        """The map of the steps after the first (which solves for the initial acceleration).

        Raises:
            IntegrationError: Asked before the first step is completed.

        """
        if not self._started:
            msg = 'the first Newmark step is not the linear map of the others: complete it first'
            raise IntegrationError(msg)
        return super().linear_step()

    def complete(self, *, ground_acc: float, restoring: float) -> None:
        """Correct step k with the force measured at the predictor, then predict step k + 1."""
        if not self._started:  # step 0: initial acceleration from equilibrium at rest
            self.a = self._mass_solve(self._rhs(ground_acc, restoring, self.d, self.v))
            self._started = True
        else:
            # Eq. of motion at k with r ~ r~ + k0 (d - d~), d = d~ + beta dt^2 a, v = v~ + g dt a
            rhs = self._rhs(ground_acc, restoring, self._d_pred, self._v_pred)
            self.a = self._lhs_solve(rhs)
            self.d = self._d_pred + self.beta * self.dt**2 * self.a
            self.v = self._v_pred + self.gamma * self.dt * self.a
        self._check()
        self.completed = self.d
        dt = self.dt
        self._d_pred = self.d + dt * self.v + (0.5 - self.beta) * dt**2 * self.a
        self._v_pred = self.v + (1 - self.gamma) * dt * self.a
        self.step += 1


def make_integrator(
    name: str, equation: EquationOfMotion, *, dt: float
) -> ChenRicles | NewmarkOperatorSplitting:
    """``cr`` or ``newmark``."""
    if name == 'cr':
        return ChenRicles(equation, dt=dt)
    if name == 'newmark':
        return NewmarkOperatorSplitting(equation, dt=dt)
    msg = f'structure.integrator: must be one of {", ".join(INTEGRATORS)}, got {name!r}'
    raise ValueError(msg)
