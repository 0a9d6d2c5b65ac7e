"""Plane frames of Euler-Bernoulli elements, and the paper's partitioned steel frame (Section 6.1).

A frame file (YAML, see ``config/frames/paper_frame.yaml``) gives nodes, sections (AISC
properties in imperial units or SI), members with the number of elements each and their end
releases, supports, the slab's added mass, Rayleigh damping and the RTHS partition (the experimental
member, the interface DOF and the test bed that stands in for it). Everything is converted to
SI on reading.

Modelling (each choice is named in the file and documented in docs/methods.md):

* Elements are 2-node Euler-Bernoulli frame elements, axial and bending, with consistent mass.
* A released member end (the pinned upper-left joint) gets its own rotation DOF, so the moment
  is zero there while the joint's translations stay shared and the consistent mass is kept.
* The slab adds a uniformly distributed mass along the member it sits on, acting in the
  directions listed (``horizontal``: the slab's inertia in the frame's sway; ``both``: also
  vertically, which brings the beam's vertical modes down among the first modes). Its value is
  solved for so that the first mode has the target frequency.
* Rayleigh damping ``C = a0 M + a1 K`` with the given ratio in the two given modes.
* For RTHS the experimental member is removed from the numerical substructure; its axial
  stiffness (about 200 times its lateral stiffness) is kept as a rigid vertical support at the
  interface node, and its lateral resistance is what the test bed (a spring-mass) provides.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.linalg import eig, eigh

from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.errors import RthsError
from rths_msgs_py.models.specimen import Specimen

__all__ = [
    'FrameError',
    'FrameModel',
    'Member',
    'PartitionedFrame',
    'Section',
    'StructuralModel',
    'modal_damping_ratios',
    'natural_frequencies',
    'rayleigh_coefficients',
]

FT, INCH, LB = 0.3048, 0.0254, 0.45359237
KSI = 6.894757293168e6
UNITS: dict[str, dict[str, float]] = {
    # factor to SI for: length, area, inertia, mass per length, modulus
    'imperial': {  # ft, in^2, in^4, lb/ft (weight per length, as AISC tables), ksi
        'length': FT,
        'area': INCH**2,
        'inertia': INCH**4,
        'mass_per_length': LB / FT,
        'modulus': KSI,
    },
    'si': {'length': 1.0, 'area': 1.0, 'inertia': 1.0, 'mass_per_length': 1.0, 'modulus': 1.0},
}
DOF_NAMES = ('ux', 'uy', 'rz')


SLAB_MASS_LIMIT = 1e8
"""The largest slab mass per length (kg/m) a frame's first frequency is solved for."""


class FrameError(RthsError, ValueError):
    """A frame file or model that cannot be used; the message names the field."""


@dataclass(frozen=True, kw_only=True)
class Section:
    """A member's cross-section in SI: area (m^2), second moment (m^4), mass per length (kg/m)."""

    name: str
    area: float
    inertia: float
    mass_per_length: float


@dataclass(frozen=True, kw_only=True)
class Member:
    """A straight member between two nodes, meshed into ``elements`` frame elements."""

    name: str
    start: str
    end: str
    section: str
    elements: int = 1
    release_start: bool = False
    release_end: bool = False


@dataclass(frozen=True, kw_only=True)
class StructuralModel:
    """``M a + C v + K d = -M iota a_g`` on the free DOFs, in SI.

    Attributes:
        mass: Mass matrix (kg, kg m^2).
        stiffness: Stiffness matrix.
        damping: Damping matrix.
        influence: Ground-motion influence vector (1 on horizontal translations).
        labels: ``node.dof`` per DOF (``member@node.rz`` for a released end's rotation).
        interface: Index of the interface DOF, or -1 when the model has none.

    """

    mass: FloatArray
    stiffness: FloatArray
    damping: FloatArray
    influence: FloatArray
    labels: tuple[str, ...]
    interface: int = -1

    @property
    def size(self) -> int:
        """Number of DOFs."""
        return int(self.mass.shape[0])


@dataclass(frozen=True, kw_only=True)
class FrameModel:
    """A plane frame read from a frame file (SI)."""

    path: Path | None
    modulus: float
    nodes: dict[str, tuple[float, float]]
    sections: dict[str, Section]
    members: tuple[Member, ...]
    supports: dict[str, tuple[str, ...]]
    slab_member: str
    slab_directions: str
    rigid_floor: bool
    first_frequency_hz: float
    damping_ratio: float
    damping_modes: tuple[int, int]
    experimental_member: str
    interface_node: str
    test_bed: Specimen

    def member(self, name: str) -> Member:
        """The member called ``name``."""
        return next(m for m in self.members if m.name == name)

    def member_length(self, member: Member) -> float:
        """A member's length in m."""
        x0, x1 = np.array(self.nodes[member.start]), np.array(self.nodes[member.end])
        return float(np.hypot(*(x1 - x0)))

    # -- assembly ----------------------------------------------------------------------------------
    def assemble(
        self, slab_mass_per_length: float, *, without: str | None = None
    ) -> tuple[FloatArray, FloatArray, tuple[str, ...], list[int]]:
        """Mass and stiffness on the free DOFs, optionally without one member.

        Returns:
            ``(M, K, labels, horizontal)``; ``horizontal`` lists the DOFs that move with the
            ground (translations in x).

        """
        dofs: dict[str, int] = {}
        floor = f'{self.member(self.slab_member).start}.ux'
        slab_nodes = (
            {self.member(self.slab_member).end}
            | {f'{self.slab_member}#{i}' for i in range(1, self.member(self.slab_member).elements)}
            if self.rigid_floor
            else set()
        )

        def dof(label: str) -> int:
            node, _, name = label.rpartition('.')
            if name == 'ux' and node in slab_nodes:  # rigid diaphragm: one sway DOF
                return dof(floor)
            return dofs.setdefault(label, len(dofs))

        fixed = {f'{node}.{d}' for node, ds in self.supports.items() for d in ds}
        if without is not None:  # the removed member's axial support, kept rigid
            fixed.add(f'{self.interface_node}.uy')
        for node in self.nodes:
            for name in DOF_NAMES:
                dof(f'{node}.{name}')
        blocks: list[tuple[list[str], FloatArray, FloatArray]] = []
        for member in self.members:
            if member.name == without:
                continue
            section = self.sections[member.section]
            slab = slab_mass_per_length if member.name == self.slab_member else 0.0
            x0 = np.array(self.nodes[member.start])
            x1 = np.array(self.nodes[member.end])
            length = float(np.hypot(*(x1 - x0))) / member.elements
            c, s = (x1 - x0) / (length * member.elements)
            labels_at = []
            for i in range(member.elements + 1):
                if i == 0:
                    node = member.start
                elif i == member.elements:
                    node = member.end
                else:
                    node = f'{member.name}#{i}'
                    for name in DOF_NAMES:
                        dof(f'{node}.{name}')
                labels_at.append(node)
            for i in range(member.elements):
                a, b = labels_at[i], labels_at[i + 1]
                rz_a, rz_b = f'{a}.rz', f'{b}.rz'
                if i == 0 and member.release_start:
                    rz_a = f'{member.name}@{a}.rz'
                    dof(rz_a)
                if i == member.elements - 1 and member.release_end:
                    rz_b = f'{member.name}@{b}.rz'
                    dof(rz_b)
                k_local = _element_stiffness(self.modulus, section, length)
                m_local = _element_mass(section, slab, self.slab_directions, length, s)
                t = _rotation(c, s)
                labels = [f'{a}.ux', f'{a}.uy', rz_a, f'{b}.ux', f'{b}.uy', rz_b]
                blocks.append((labels, t.T @ k_local @ t, t.T @ m_local @ t))
        n = len(dofs)
        m_full, k_full = np.zeros((n, n)), np.zeros((n, n))
        for labels, k_e, m_e in blocks:
            idx = [dof(label) for label in labels]
            rows, cols = np.ix_(idx, idx)
            np.add.at(k_full, (rows, cols), k_e)  # add.at: a rigid floor repeats an index
            np.add.at(m_full, (rows, cols), m_e)
        touched = {label for labels, _, _ in blocks for label in labels}
        free = [label for label in dofs if label not in fixed and label in touched]
        idx = [dofs[label] for label in free]
        horizontal = [i for i, label in enumerate(free) if label.endswith('.ux')]
        return m_full[np.ix_(idx, idx)], k_full[np.ix_(idx, idx)], tuple(free), horizontal

    def _model(
        self,
        slab_mass_per_length: float,
        *,
        without: str | None,
        bed: Specimen | None,
        damping_from: tuple[float, float] | None = None,
    ) -> StructuralModel:
        m, k, labels, horizontal = self.assemble(slab_mass_per_length, without=without)
        influence = np.zeros(len(labels))
        influence[horizontal] = 1.0
        interface = labels.index(f'{self.interface_node}.ux')
        if bed is not None:
            m[interface, interface] += bed.mass_kg
            k[interface, interface] += bed.stiffness_n_per_m
        a0, a1 = rayleigh_coefficients(m, k, self.damping_ratio, self.damping_modes)
        if damping_from is not None:
            a0, a1 = damping_from
        c = a0 * m + a1 * k
        return StructuralModel(
            mass=m, stiffness=k, damping=c, influence=influence, labels=labels, interface=interface
        )

    # -- the paper's frame -------------------------------------------------------------------------
    def slab_mass_per_length(self) -> float:
        """The slab's mass per length (kg/m) that puts the whole frame's first mode on target.

        The mass matrix is linear in the slab's mass, ``M(m) = M0 + m Ms``, and adding mass
        lowers every frequency, so the wanted ``m`` is the smallest ``m >= 0`` at which
        ``K - w^2 M(m)`` turns singular (``w`` the target): the smallest non-negative
        eigenvalue of the pencil ``(K - w^2 M0, w^2 Ms)``, exact, with no iteration.

        Raises:
            FrameError: No slab mass in 0..1e8 kg/m reaches the target.

        """
        m0, k, _, _ = self.assemble(0.0)
        slab = self.assemble(1.0)[0] - m0
        bare = float(natural_frequencies(m0, k)[0])
        w2 = (2 * np.pi * self.first_frequency_hz) ** 2
        roots = eig(k - w2 * m0, w2 * slab, right=False)
        finite = roots[np.isfinite(roots)]
        real = finite[np.abs(finite.imag) <= 1e-9 * np.abs(finite)].real
        reachable = np.sort(real[(real >= 0) & (real <= SLAB_MASS_LIMIT)])
        if bare < self.first_frequency_hz or reachable.size == 0:
            msg = (
                f'slab.first_frequency_hz: {self.first_frequency_hz:g} Hz is out of reach '
                f'(bare frame {bare:.4g} Hz)'
            )
            raise FrameError(msg)
        return float(reachable[0])

    def partition(self) -> PartitionedFrame:
        """Split the frame for RTHS, with the slab mass solved for.

        Returns:
            The whole frame, the reference (test bed in place of the experimental member) and
            the numerical substructure.

        """
        slab = self.slab_mass_per_length()
        whole = self._model(slab, without=None, bed=None)
        reference = self._model(slab, without=self.experimental_member, bed=self.test_bed)
        bed = self.test_bed
        i = reference.interface
        e = np.zeros(reference.size)
        e[i] = 1.0
        outer = np.outer(e, e)
        numerical = StructuralModel(
            mass=reference.mass - bed.mass_kg * outer,
            stiffness=reference.stiffness - bed.stiffness_n_per_m * outer,
            damping=reference.damping - bed.damping_n_s_per_m * outer,
            influence=reference.influence,
            labels=reference.labels,
            interface=i,
        )
        return PartitionedFrame(
            frame=self,
            slab_mass_per_length=slab,
            whole=whole,
            reference=reference,
            numerical=numerical,
        )


@dataclass(frozen=True, kw_only=True)
class PartitionedFrame:
    """A frame split for RTHS.

    Attributes:
        frame: The frame description.
        slab_mass_per_length: Solved slab mass (kg/m).
        whole: The whole frame, every member numerical (whose first mode is the target).
        reference: The frame with the test bed in place of the experimental member, whose
            Rayleigh damping (5 % in its modes 1 and 2) serves both reference and RTHS.
        numerical: The numerical substructure: ``reference`` minus the test bed's mass,
            stiffness and damping at the interface (the test bed's own damping is measured,
            the rest of the Rayleigh damping is numerical).

    """

    frame: FrameModel
    slab_mass_per_length: float
    whole: StructuralModel
    reference: StructuralModel
    numerical: StructuralModel

    def summary(self) -> dict[str, Any]:
        """Frequencies, damping and masses, for reports."""
        out: dict[str, Any] = {'slab_mass_per_length_kg_m': self.slab_mass_per_length}
        slab = self.frame.member(self.frame.slab_member)
        out['slab_mass_kg'] = self.slab_mass_per_length * self.frame.member_length(slab)
        for name in ('whole', 'reference'):
            model: StructuralModel = getattr(self, name)
            freqs = natural_frequencies(model.mass, model.stiffness)
            ratios = modal_damping_ratios(model)
            out[name] = {
                'frequencies_hz': [float(f) for f in freqs[:4]],
                'damping_ratios': [float(z) for z in ratios[:4]],
                'dofs': model.size,
            }
        return out


# -- element matrices --------------------------------------------------------------------------
def _element_stiffness(modulus: float, section: Section, length: float) -> FloatArray:
    """Euler-Bernoulli frame element, local DOFs (u1, v1, r1, u2, v2, r2)."""
    ea, ei, ell = modulus * section.area / length, modulus * section.inertia, length
    b = (
        ei
        / ell**3
        * np.array(
            [
                [12, 6 * ell, -12, 6 * ell],
                [6 * ell, 4 * ell**2, -6 * ell, 2 * ell**2],
                [-12, -6 * ell, 12, -6 * ell],
                [6 * ell, 2 * ell**2, -6 * ell, 4 * ell**2],
            ]
        )
    )
    k = np.zeros((6, 6))
    k[np.ix_([0, 3], [0, 3])] = ea * np.array([[1, -1], [-1, 1]])
    k[np.ix_([1, 2, 4, 5], [1, 2, 4, 5])] = b
    return k


def _element_mass(
    section: Section, slab: float, directions: str, length: float, sine: float
) -> FloatArray:
    """Consistent mass: the section's own mass in both directions, the slab's as asked."""
    ell = length
    axial = np.array([[140, 70], [70, 140]]) * ell / 420
    bending = (
        np.array(
            [
                [156, 22 * ell, 54, -13 * ell],
                [22 * ell, 4 * ell**2, 13 * ell, -3 * ell**2],
                [54, 13 * ell, 156, -22 * ell],
                [-13 * ell, -3 * ell**2, -22 * ell, 4 * ell**2],
            ]
        )
        * ell
        / 420
    )
    mu_axial = mu_transverse = section.mass_per_length
    if directions == 'both':
        mu_axial += slab
        mu_transverse += slab
    elif slab:  # horizontal only: the member must be horizontal, its axis is the sway direction
        if abs(sine) > 1e-9:
            msg = 'slab.directions: horizontal needs the slab member to be horizontal'
            raise FrameError(msg)
        mu_axial += slab
    m = np.zeros((6, 6))
    m[np.ix_([0, 3], [0, 3])] = mu_axial * axial
    m[np.ix_([1, 2, 4, 5], [1, 2, 4, 5])] = mu_transverse * bending
    return m


def _rotation(c: float, s: float) -> FloatArray:
    r = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    t = np.zeros((6, 6))
    t[:3, :3] = r
    t[3:, 3:] = r
    return t


# -- modal quantities --------------------------------------------------------------------------
def natural_frequencies(mass: FloatArray, stiffness: FloatArray) -> FloatArray:
    """Natural frequencies in Hz, ascending."""
    w2 = eigh(stiffness, mass, eigvals_only=True)
    return np.sqrt(np.maximum(w2, 0.0)) / (2 * np.pi)


def rayleigh_coefficients(
    mass: FloatArray, stiffness: FloatArray, ratio: float, modes: tuple[int, int]
) -> tuple[float, float]:
    """``(a0, a1)`` of ``C = a0 M + a1 K`` with damping ``ratio`` in the two modes (1-based)."""
    w = 2 * np.pi * natural_frequencies(mass, stiffness)
    wi, wj = w[modes[0] - 1], w[modes[1] - 1]
    a0 = 2 * ratio * wi * wj / (wi + wj)
    a1 = 2 * ratio / (wi + wj)
    return float(a0), float(a1)


def modal_damping_ratios(model: StructuralModel) -> FloatArray:
    """Each mode's damping ratio ``phi' C phi / (2 w phi' M phi)`` (classical damping)."""
    w2, phi = eigh(model.stiffness, model.mass)
    w = np.sqrt(np.maximum(w2, 0.0))
    c_modal = np.einsum('ij,ik,kj->j', phi, model.damping, phi)
    m_modal = np.einsum('ij,ik,kj->j', phi, model.mass, phi)
    return c_modal / (2 * w * m_modal)


# -- reading -----------------------------------------------------------------------------------
