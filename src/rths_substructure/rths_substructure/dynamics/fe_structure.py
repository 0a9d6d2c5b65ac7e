"""Structures from finite-element matrices: ``K`` and ``M`` (and ``C``) read from CSV files.

A structure is ``M u'' + C u' + K u = -M l a_g - F`` on its equations (SI units), with ``l``
the ground's influence vector and ``F`` the forces the experimental substructure returns at
the interface DOFs. The matrices come from any finite-element program's export (one row of
comma-separated numbers per line, as SAP2000 or OpenSees write them); ``C`` from a file or as
Rayleigh damping (:func:`rayleigh_coefficients`). Equations are named by a joint table
(:func:`read_joint_dofs`, ``JOINT.DOF``). A partitioned test's numerical substructure is the
reference structure less a model of the physical part (:meth:`FeStructure.less`), and both are
stepped by Newmark's constant average acceleration (:class:`NewmarkAverageAcceleration`),
written as the maRTHS benchmark writes it.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import numpy.typing as npt
from scipy.linalg import eigh, lu_factor
from scipy.linalg.lapack import dgetrs

from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.errors import RthsError

__all__ = [
    'FeModelError',
    'FePart',
    'FeStructure',
    'NewmarkAverageAcceleration',
    'rayleigh_coefficients',
    'read_joint_dofs',
    'read_matrix_csv',
    'static_condensation',
]

SYMMETRY_TOLERANCE = 1e-9
"""Relative asymmetry allowed in a matrix read from a file (exports print a finite number of
digits)."""


class FeModelError(RthsError, ValueError):
    """A matrix file, joint table or structure that cannot be used; the message names it."""


def read_matrix_csv(path: Path, *, size: int | None = None, symmetric: bool = True) -> FloatArray:
    """A square matrix from a CSV file: one row per line, comma-separated numbers.

    Raises:
        FeModelError: A missing file, a field that is not a finite number (``FILE:LINE:
            column N``), rows of different lengths, a matrix that is not square, not of
            ``size``, or not symmetric.

    """
    if not path.is_file():
        msg = f'{path}: no such matrix file'
        raise FeModelError(msg)
    rows: list[list[float]] = []
    with path.open(newline='', encoding='utf-8') as handle:
        for number, fields in enumerate(csv.reader(handle), start=1):
            if not fields or all(not f.strip() for f in fields):
                continue
            row = []
            for column, field in enumerate(fields, start=1):
                try:
                    value = float(field)
                except ValueError:
                    value = math.nan
                if not math.isfinite(value):
                    msg = f'{path}:{number}: column {column}: not a finite number: {field!r}'
                    raise FeModelError(msg)
                row.append(value)
            if rows and len(row) != len(rows[0]):
                msg = f'{path}:{number}: {len(row)} numbers, the first row has {len(rows[0])}'
                raise FeModelError(msg)
            rows.append(row)
    matrix = np.array(rows, dtype=float)
    if matrix.ndim != 2 or matrix.shape[0] != matrix.shape[1] or matrix.shape[0] == 0:
        msg = f'{path}: expected a square matrix, got {matrix.shape[0]} rows of {matrix.shape[-1]}'
        raise FeModelError(msg)
    if size is not None and matrix.shape[0] != size:
        msg = f'{path}: expected {size} x {size}, got {matrix.shape[0]} x {matrix.shape[1]}'
        raise FeModelError(msg)
    scale = float(np.max(np.abs(matrix)))
    if symmetric and np.max(np.abs(matrix - matrix.T)) > SYMMETRY_TOLERANCE * scale:
        msg = f'{path}: the matrix is not symmetric'
        raise FeModelError(msg)
    return matrix


JOINT_DOFS = ('Ux', 'Uy', 'Uz', 'Rx', 'Ry', 'Rz')


def read_joint_dofs(path: Path, *, equations: int) -> tuple[str, ...]:
    """Each equation's name, ``JOINT.DOF``, from a joint table (``Joint,Ux,Uy,Uz,Rx,Ry,Rz``).

    Each row gives a joint's 1-based equation per DOF (0: restrained or absent); an equation
    that several joints share (a rigid floor's translation) is named by the first. An equation
    no joint names is ``eqN``.

    Raises:
        FeModelError: A missing file, a header other than the one above, a field that is not a
            whole number, or an equation outside ``1..equations`` (``FILE:LINE``).

    """
    if not path.is_file():
        msg = f'{path}: no such joint table'
        raise FeModelError(msg)
    names: dict[int, str] = {}
    with path.open(newline='', encoding='utf-8') as handle:
        reader = csv.reader(handle)
        header = [h.strip() for h in next(reader, [])]
        if header != ['Joint', *JOINT_DOFS]:
            msg = f'{path}:1: expected the header Joint,{",".join(JOINT_DOFS)}, got {header}'
            raise FeModelError(msg)
        for number, fields in enumerate(reader, start=2):
            if not fields:
                continue
            try:
                joint, *dofs = (int(f) for f in fields)
            except ValueError:
                msg = f'{path}:{number}: expected whole numbers, got {fields}'
                raise FeModelError(msg) from None
            if len(dofs) != len(JOINT_DOFS):
                msg = f'{path}:{number}: expected {len(JOINT_DOFS)} DOFs, got {len(dofs)}'
                raise FeModelError(msg)
            for name, equation in zip(JOINT_DOFS, dofs, strict=True):
                if equation == 0:
                    continue
                if not 1 <= equation <= equations:
                    msg = f'{path}:{number}: equation {equation} outside 1..{equations}'
                    raise FeModelError(msg)
                names.setdefault(equation - 1, f'{joint}.{name}')
    return tuple(names.get(i, f'eq{i + 1}') for i in range(equations))


def rayleigh_coefficients(*, omega_i: float, omega_j: float, zeta: float) -> tuple[float, float]:
    """``(a_M, a_K)`` of ``C = a_M M + a_K K`` with damping ratio ``zeta`` at both frequencies.

    Raises:
        FeModelError: Frequencies that are not two different positive numbers, or a negative
            ratio.

    """
    if not (omega_i > 0 and omega_j > 0 and omega_i != omega_j) or not zeta >= 0:
        msg = (
            f'Rayleigh damping needs two different positive frequencies and a ratio >= 0, got '
            f'{omega_i!r}, {omega_j!r} rad/s and {zeta!r}'
        )
        raise FeModelError(msg)
    a_m, a_k = np.linalg.solve(
        0.5 * np.array([[1.0 / omega_i, omega_i], [1.0 / omega_j, omega_j]]), [zeta, zeta]
    )
    return float(a_m), float(a_k)


def static_condensation(
    mass: FloatArray, stiffness: FloatArray, *, keep: int | None = None
) -> tuple[FloatArray, npt.NDArray[np.intp]]:
    """Guyan's condensation of the DOFs without mass (``keep`` kept whatever its mass).

    Returns:
        ``T`` (``u = T u_kept``, the massless DOFs following statically) and the kept DOFs.

    """
    massless = ~np.any(mass != 0.0, axis=1)
    if keep is not None:
        massless[keep] = False
    kept, gone = np.flatnonzero(~massless), np.flatnonzero(massless)
    transform = np.eye(mass.shape[0])[:, kept]
    if gone.size:
        transform[gone] = -np.linalg.solve(
            stiffness[np.ix_(gone, gone)], stiffness[np.ix_(gone, kept)]
        )
    return transform, kept


@dataclass(frozen=True, kw_only=True)
class FePart:
    """A model of a part of a structure on some of its equations (the physical substructure).

    Attributes:
        dofs: The equations it acts on, by name (``7.Ux``).
        mass: Its mass matrix on those equations (taken off the structure's).
        stiffness: Its stiffness matrix.
        damping: Its damping matrix.

    """

    dofs: tuple[str, ...]
    mass: FloatArray
    stiffness: FloatArray
    damping: FloatArray


@dataclass(frozen=True, kw_only=True)
class FeStructure:
    """``M u'' + C u' + K u = -M l a_g - F`` on named equations (SI).

    Attributes:
        mass: ``M`` (kg, kg m^2); rows of zeros for DOFs without mass.
        stiffness: ``K``.
        damping: ``C``.
        influence: ``l``: 1 on the equations the ground moves.
        labels: Each equation's name.

    """

    mass: FloatArray
    stiffness: FloatArray
    damping: FloatArray
    influence: FloatArray
    labels: tuple[str, ...]

    @property
    def size(self) -> int:
        """Number of equations."""
        return int(self.mass.shape[0])

    def index(self, label: str) -> int:
        """The equation named ``label``.

        Raises:
            FeModelError: No equation has that name.

        """
        try:
            return self.labels.index(label)
        except ValueError:
            msg = f'{label}: no such equation (the structure has {", ".join(self.labels)})'
            raise FeModelError(msg) from None

    def condensed(self) -> tuple[FloatArray, FloatArray]:
        """``(M, K)`` with the DOFs without mass condensed out statically (Guyan)."""
        transform, _ = static_condensation(self.mass, self.stiffness)
        return (
            transform.T @ self.mass @ transform,
            transform.T @ self.stiffness @ transform,
        )

    def natural_frequencies_rad_s(self) -> FloatArray:
        """The undamped natural frequencies (rad/s, ascending) of the condensed structure."""
        mass, stiffness = self.condensed()
        return np.sqrt(np.clip(eigh(stiffness, mass, eigvals_only=True), 0.0, None))

    def less(self, part: FePart, *, mass_dofs: tuple[str, ...] | None = None) -> FeStructure:
        """The structure without ``part``: its matrices taken off at its equations.

        ``mass_dofs`` (default: all of ``part.dofs``) are the equations whose mass is taken off
        (a reference without rotational mass loses only its translations').

        Raises:
            FeModelError: A part whose matrices do not match its equations, or an equation or
                mass DOF the structure does not have.

        """
        n = len(part.dofs)
        for name in ('mass', 'stiffness', 'damping'):
            if getattr(part, name).shape != (n, n):
                msg = f'part.{name}: expected {n} x {n} for {", ".join(part.dofs)}'
                raise FeModelError(msg)
        index = [self.index(label) for label in part.dofs]
        keep_mass = set(part.dofs if mass_dofs is None else mass_dofs)
        unknown = sorted(keep_mass - set(part.dofs))
        if unknown:
            msg = f'mass_dofs: {unknown[0]} is not one of the part DOFs {", ".join(part.dofs)}'
            raise FeModelError(msg)
        mask = np.array([label in keep_mass for label in part.dofs], dtype=float)
        block = np.ix_(index, index)
        mass, stiffness, damping = self.mass.copy(), self.stiffness.copy(), self.damping.copy()
        mass[block] -= part.mass * np.outer(mask, mask)
        stiffness[block] -= part.stiffness
        damping[block] -= part.damping
        return replace(self, mass=mass, stiffness=stiffness, damping=damping)


class NewmarkAverageAcceleration:
    """Newmark's constant average acceleration (``gamma = 1/2``, ``beta = 1/4``), one step a call.

    Written as the maRTHS benchmark writes it: from rest (``U, V, A = 0``), each step solves
    ``K_bar U_1 = M (a0 U_0 + a2 V_0 + a3 A_0) + C (a1 U_0 + a4 V_0 + a5 A_0) - F - M l a_g``
    with ``K_bar = K + a0 M + a1 C`` factorised once, then
    ``A_1 = a0 (U_1 - U_0) - a2 V_0 - a3 A_0`` and ``V_1 = V_0 + a7 A_1 + a6 A_0``.

    Raises:
        FeModelError: A rate that is not a positive number.

    """

    def __init__(self, structure: FeStructure, *, rate_hz: float) -> None:
        if not math.isfinite(rate_hz) or rate_hz <= 0:
            msg = f'rate_hz: must be a positive number, got {rate_hz!r}'
            raise FeModelError(msg)
        dt = 1.0 / rate_hz
        beta, gamma = 0.25, 0.5
        self._a = (
            1.0 / (beta * dt * dt),
            gamma / (beta * dt),
            1.0 / (beta * dt),
            1.0 / (2.0 * beta) - 1.0,
            gamma / beta - 1.0,
            dt / 2.0 * (gamma / beta - 2.0),
            dt * (1.0 - gamma),
            gamma * dt,
        )
        a0, a1, a2, a3, a4, a5 = self._a[:6]
        m, c = structure.mass, structure.damping
        # The right-hand side's history terms as one product with the state (U_0, V_0, A_0).
        self._history = np.hstack([a0 * m + a1 * c, a2 * m + a4 * c, a3 * m + a5 * c])
        self._ground_load = structure.mass @ structure.influence
        self._lu, self._pivots = lu_factor(structure.stiffness + a0 * m + a1 * c)
        n = structure.size
        self._state = np.zeros(3 * n)
        self._size = n

    @property
    def displacement(self) -> FloatArray:
        """The displacements ``U`` of the last step (a view; copy to keep)."""
        return self._state[: self._size]

    @property
    def velocity(self) -> FloatArray:
        """The velocities ``V`` of the last step (a view; copy to keep)."""
        return self._state[self._size : 2 * self._size]

    @property
    def acceleration(self) -> FloatArray:
        """The accelerations ``A`` of the last step (a view; copy to keep)."""
        return self._state[2 * self._size :]

    def step(self, ground_accel: float, force: npt.ArrayLike | None = None) -> FloatArray:
        """Advance one step under ``ground_accel`` (m/s^2) and interface forces ``F``.

        Returns:
            The new displacements (a copy).

        """
        a0, _, a2, a3, _, _, a6, a7 = self._a
        n = self._size
        state = self._state
        rhs = self._history @ state - self._ground_load * ground_accel
        if force is not None:
            rhs -= np.asarray(force, dtype=float)
        u1 = dgetrs(self._lu, self._pivots, rhs)[0]
        u0, v0, acc0 = state[:n], state[n : 2 * n], state[2 * n :]
        acc1 = a0 * (u1 - u0) - a2 * v0 - a3 * acc0
        state[n : 2 * n] = v0 + a7 * acc1 + a6 * acc0
        state[2 * n :] = acc1
        state[:n] = u1
        return u1

    def response(self, ground_accel: npt.ArrayLike) -> FloatArray:
        """Displacements ``(steps, n)`` under ``ground_accel`` alone, from rest (no ``F``).

        Row ``k`` is the state after the step with ``ground_accel[k]`` (the benchmark's ``U_k``).
        """
        ag = np.asarray(ground_accel, dtype=float)
        out = np.empty((ag.size, self.displacement.size))
        for k, value in enumerate(ag):
            out[k] = self.step(float(value))
        return out


def load_fe_structure(path: Path) -> FeStructure:
    """A structure from a file that names its matrices (a lab's own K, M and C, or Rayleigh).

    The file (YAML)::

        structure:
          stiffness: K.csv          # each relative to the file
          mass: M.csv
          damping: {rayleigh: {omega_i_rad_s: 13.493, omega_j_rad_s: 165.125, zeta: 0.05}}
          # or damping: {file: C.csv}
          joints: joint_dofs.csv    # the equations' names (JOINT.DOF)
          ground: Ux                # the DOF the ground moves (influence 1)

    Raises:
        FeModelError: A missing file or field, or one that cannot be used (named).

    """
    from rths_msgs_py.files import number_field, read_mapping

    doc = read_mapping(
        path, error=FeModelError, missing='{path}: no such structure file', shape="'structure:'"
    )
    tree = doc.get('structure')
    if not isinstance(tree, dict):
        msg = f'{path}: structure: expected a mapping (stiffness, mass, damping, joints, ground)'
        raise FeModelError(msg)

    def named_file(key: str, tree: dict[str, object] = tree, where: str = 'structure') -> Path:
        value = tree.get(key)
        if not isinstance(value, str) or not value:
            msg = f'{path}: {where}.{key}: expected a file name, got {value!r}'
            raise FeModelError(msg)
        return path.parent / value

    stiffness = read_matrix_csv(named_file('stiffness'))
    size = stiffness.shape[0]
    mass = read_matrix_csv(named_file('mass'), size=size)
    labels = read_joint_dofs(named_file('joints'), equations=size)
    damping_tree = tree.get('damping')
    if not isinstance(damping_tree, dict) or len(damping_tree) != 1:
        msg = f'{path}: structure.damping: expected one of rayleigh: {{...}} or file: C.csv'
        raise FeModelError(msg)
    if 'file' in damping_tree:
        damping = read_matrix_csv(named_file('file', damping_tree, 'structure.damping'), size=size)
    elif isinstance(damping_tree.get('rayleigh'), dict):
        ray = damping_tree['rayleigh']
        where = 'structure.damping.rayleigh'
        omega_i, omega_j, zeta = (
            number_field(ray, key, error=FeModelError, where=where, file=path, minimum=0.0,
                         above=True)
            for key in ('omega_i_rad_s', 'omega_j_rad_s', 'zeta')
        )  # fmt: skip
        a_m, a_k = rayleigh_coefficients(omega_i=omega_i, omega_j=omega_j, zeta=zeta)
        damping = a_m * mass + a_k * stiffness
    else:
        msg = f'{path}: structure.damping: expected one of rayleigh: {{...}} or file: C.csv'
        raise FeModelError(msg)
    ground = tree.get('ground')
    if ground not in JOINT_DOFS:
        msg = f'{path}: structure.ground: must be one of {", ".join(JOINT_DOFS)}, got {ground!r}'
        raise FeModelError(msg)
    influence = np.array([label.endswith(f'.{ground}') for label in labels], dtype=float)
    return FeStructure(
        mass=mass, stiffness=stiffness, damping=damping, influence=influence, labels=labels
    )
