"""Building cases of the vRTHS benchmark: the whole structure's M, K, C and its specimen.

A case file (``config/vrths/case_n.yaml``) gives ``M_kg``, ``K_n_per_m``, ``C_n_s_per_m``, the
experimental DOF and the specimen; an OpenSees script of the whole structure
(:mod:`rths_substructure.dynamics.opensees_model`) may stand in for it. The partitioned test
built on a case is :mod:`rths_substructure.dynamics.partitioned`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.errors import RthsError
from rths_msgs_py.files import number_field, read_mapping
from rths_msgs_py.models.specimen import specimen_damping

__all__ = ['FrameCase', 'PartitionError', 'load_frame_case']

CASE_FIELDS = ('M_kg', 'K_n_per_m', 'C_n_s_per_m', 'experimental_dof', 'specimen')
SPECIMEN_FIELDS = ('mass_kg', 'stiffness_n_per_m', 'damping_ratio')
SYMMETRY_TOLERANCE = 1e-9
"""Relative asymmetry allowed in ``M``, ``K``, ``C`` (the package's ``K`` is symmetric only to
its printed digits)."""


class PartitionError(RthsError, ValueError):
    """A building case, ground motion or substructure call that cannot be used.

    The message names the file and the field (``case_1.yaml: specimen.mass_kg: ...``).
    """


@dataclass(frozen=True, kw_only=True)
class FrameCase:
    """A partitioning case of the benchmark: the whole structure and its specimen (SI).

    Attributes:
        m: Mass matrix of the whole structure (kg), ``n x n`` (3 in the benchmark).
        k: Stiffness matrix (N/m).
        c: Damping matrix (N s/m).
        experimental_dof: Zero-based DOF of the experimental substructure (0: the first floor).
        specimen_mass_kg: ``me``.
        specimen_stiffness_n_per_m: ``ke``.
        specimen_damping_n_s_per_m: ``ce``.
        path: The file it was read from, if any.

    """

    m: FloatArray
    k: FloatArray
    c: FloatArray
    experimental_dof: int
    specimen_mass_kg: float
    specimen_stiffness_n_per_m: float
    specimen_damping_n_s_per_m: float
    path: Path | None = None

    @property
    def size(self) -> int:
        """Number of DOFs."""
        return int(self.m.shape[0])

    def experimental(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(ME, KE, CE)``: zero except their ``(dof, dof)`` entry, ``me``, ``ke``, ``ce``."""
        out = []
        for value in (
            self.specimen_mass_kg,
            self.specimen_stiffness_n_per_m,
            self.specimen_damping_n_s_per_m,
        ):
            e = np.zeros_like(self.m)
            e[self.experimental_dof, self.experimental_dof] = value
            out.append(e)
        return out[0], out[1], out[2]

    def numerical(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(MN, KN, CN) = (M - ME, K - KE, C - CE)``, the numerical substructure."""
        me, ke, ce = self.experimental()
        return self.m - me, self.k - ke, self.c - ce

    def with_specimen(self, mass: float, stiffness: float, damping: float) -> FrameCase:
        """The same structure with another specimen (a perturbed trial).

        The whole structure's ``(dof, dof)`` entries change by the difference, so ``MN, KN,
        CN`` stay those of the file and the reference includes the new specimen.

        Args:
            mass: ``me`` in kg.
            stiffness: ``ke`` in N/m.
            damping: ``ce`` in N s/m (see :func:`specimen_damping`).

        Raises:
            PartitionError: A value that is not finite and positive (``damping`` may be 0).

        """
        for name, value in (('mass', mass), ('stiffness', stiffness)):
            if not math.isfinite(value) or value <= 0:
                msg = f'specimen.{name}: must be a positive number, got {value!r}'
                raise PartitionError(msg)
        if not math.isfinite(damping) or damping < 0:
            msg = f'specimen.damping: must be >= 0, got {damping!r}'
            raise PartitionError(msg)
        mn, kn, cn = self.numerical()
        d = self.experimental_dof
        m, k, c = mn.copy(), kn.copy(), cn.copy()
        m[d, d] += mass
        k[d, d] += stiffness
        c[d, d] += damping
        return replace(
            self,
            m=m,
            k=k,
            c=c,
            specimen_mass_kg=float(mass),
            specimen_stiffness_n_per_m=float(stiffness),
            specimen_damping_n_s_per_m=float(damping),
        )


def load_frame_case(path: Path) -> FrameCase:
    """Read a building-case file (``config/vrths/case_n.yaml``), or an OpenSees model of one.

    Fields: ``M_kg``, ``K_n_per_m``, ``C_n_s_per_m`` (square, same size, finite, symmetric,
    ``M`` positive definite), ``experimental_dof`` (zero-based), ``specimen: {mass_kg,
    stiffness_n_per_m, damping_ratio}``; ``ce = 2 damping_ratio sqrt(ke me)``. A ``.py`` file
    is an OpenSees model script of the whole structure
    (:mod:`rths_substructure.dynamics.opensees_model`, e.g. ``config/opensees/vrths_case1.py``):
    its ``M``, ``K``, ``C`` as OpenSees assembles them, its interface as the experimental DOF
    and its test bed as the specimen.

    Raises:
        PartitionError: Missing file, bad YAML, or a bad field, in one line
            (``FILE: field: reason``).
        OpenSeesModelError: A model script that cannot be used (its file and line).

    """
    if Path(path).suffix == '.py':
        return _case_from_opensees(Path(path))
    doc = read_mapping(
        path,
        error=PartitionError,
        missing='{path}: no such building-case file',
        shape='a mapping with M_kg, K_n_per_m, C_n_s_per_m, experimental_dof, specimen',
    )
    try:
        return _case_from_mapping(doc, path)
    except PartitionError as err:
        msg = f'{path}: {err}'
        raise PartitionError(msg) from None


def _case_from_opensees(path: Path) -> FrameCase:
    from rths_substructure.dynamics.opensees_model import load_opensees_model

    model = load_opensees_model(path, part='reference')
    bed = model.test_bed
    if bed.mass_kg >= model.mass[model.interface, model.interface]:
        msg = (
            f"{path}: rths.test_bed: {bed.mass_kg} kg is not less than the whole structure's "
            f'{model.mass[model.interface, model.interface]} kg at the interface'
        )
        raise PartitionError(msg)
    return FrameCase(
        m=model.mass,
        k=model.stiffness,
        c=model.damping,
        experimental_dof=model.interface,
        specimen_mass_kg=bed.mass_kg,
        specimen_stiffness_n_per_m=bed.stiffness_n_per_m,
        specimen_damping_n_s_per_m=bed.damping_n_s_per_m,
        path=path,
    )


def _case_from_mapping(doc: Mapping[str, Any], path: Path) -> FrameCase:
    unknown = sorted(str(key) for key in doc if key not in CASE_FIELDS)
    if unknown:
        msg = f'{unknown[0]}: unknown field (expected {", ".join(CASE_FIELDS)})'
        raise PartitionError(msg)
    m = _matrix(doc, 'M_kg')
    k = _matrix(doc, 'K_n_per_m', size=m.shape[0])
    c = _matrix(doc, 'C_n_s_per_m', size=m.shape[0])
    if np.linalg.eigvalsh((m + m.T) / 2).min() <= 0:
        msg = 'M_kg: must be positive definite'
        raise PartitionError(msg)
    dof = doc.get('experimental_dof')
    if isinstance(dof, bool) or not isinstance(dof, int) or not 0 <= dof < m.shape[0]:
        msg = f'experimental_dof: must be an integer in 0..{m.shape[0] - 1}, got {dof!r}'
        raise PartitionError(msg)
    spec = doc.get('specimen')
    if not isinstance(spec, Mapping):
        msg = f'specimen: expected a mapping with {", ".join(SPECIMEN_FIELDS)}'
        raise PartitionError(msg)
    unknown = sorted(str(key) for key in spec if key not in SPECIMEN_FIELDS)
    if unknown:
        msg = f'specimen.{unknown[0]}: unknown field (expected {", ".join(SPECIMEN_FIELDS)})'
        raise PartitionError(msg)
    me = _number(spec, 'mass_kg')
    ke = _number(spec, 'stiffness_n_per_m')
    zeta = _number(spec, 'damping_ratio', positive=False)
    if me >= m[dof, dof]:
        msg = f'specimen.mass_kg: {me} kg is not less than M_kg[{dof}][{dof}] = {m[dof, dof]} kg'
        raise PartitionError(msg)
    return FrameCase(
        m=m,
        k=k,
        c=c,
        experimental_dof=dof,
        specimen_mass_kg=me,
        specimen_stiffness_n_per_m=ke,
        specimen_damping_n_s_per_m=specimen_damping(
            mass_kg=me, stiffness_n_per_m=ke, damping_ratio=zeta
        ),
        path=path,
    )


def _matrix(doc: Mapping[str, Any], key: str, *, size: int | None = None) -> FloatArray:
    raw = doc.get(key)
    if raw is None:
        msg = f'{key}: missing (a square matrix, a list of rows)'
        raise PartitionError(msg)
    try:
        a = np.array(raw, dtype=float)
    except (TypeError, ValueError):
        msg = f'{key}: expected a square matrix of numbers (a list of rows)'
        raise PartitionError(msg) from None
    if a.ndim != 2 or a.shape[0] != a.shape[1] or a.shape[0] == 0:
        msg = f'{key}: expected a square matrix (a list of rows), got shape {a.shape}'
        raise PartitionError(msg)
    if size is not None and a.shape[0] != size:
        msg = f'{key}: expected {size} x {size} like M_kg, got {a.shape[0]} x {a.shape[1]}'
        raise PartitionError(msg)
    if not np.all(np.isfinite(a)):
        msg = f'{key}: every entry must be a finite number'
        raise PartitionError(msg)
    if np.max(np.abs(a - a.T)) > SYMMETRY_TOLERANCE * np.max(np.abs(a)):
        msg = f'{key}: must be symmetric'
        raise PartitionError(msg)
    return a


def _number(tree: Mapping[str, Any], key: str, *, positive: bool = True) -> float:
    return number_field(
        tree, key, where='specimen', error=PartitionError, minimum=0.0, above=positive
    )
