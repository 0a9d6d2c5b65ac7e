"""Numerical substructures from OpenSees models (OpenSeesPy scripts).

A model file is a Python script that defines ``build(ops, rths)``. rths calls it with the
``openseespy.opensees`` module (``ops``, after ``ops.wipe()``) and a :class:`ModelDeclaration`
(``rths``). The script builds the numerical substructure with OpenSees's own commands (nodes,
elements, materials, masses, constraints, ``ops.rayleigh``) and declares through ``rths`` what
the loop needs:

* ``rths.interface(node=..., dof=...)``: the interface DOF (where the experimental
  substructure's measured restoring force acts and whose displacement is imposed);
* ``rths.ground(direction=...)``: the DOF direction the ground acceleration moves (the
  influence vector: 1 on every free DOF of that direction);
* ``rths.test_bed(mass_kg=..., stiffness_n_per_m=..., damping_n_s_per_m=...)``: the physical
  part standing in for the removed member, for the reference (the same loop with a perfect
  transfer system) and the integrator's interface stiffness; its earthquake force
  ``-m a_g`` is applied numerically at the interface, as for the built-in frames.

The model is read into ``M a + C v + K d + e r = -(M iota + e m) a_g``: OpenSees assembles
``M``, ``C`` and ``K`` (``integrator GimmeMCK``, constraints by transformation, so equal-DOF
ties such as a rigid diaphragm and released member ends are OpenSees's), and the loop steps it
with rths's integrators (:mod:`rths_substructure.dynamics.integrators`). The matrices are read
at rest, so the model must be linear (elastic elements and materials, linear geometric
transformations). The model is built again in every process that loads it (OpenSees keeps one
domain per process, wiped here before each build).
"""

from __future__ import annotations

import importlib.util
import math
import traceback
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import numpy as np

from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.errors import RthsError
from rths_msgs_py.models.specimen import Specimen
from rths_substructure.dynamics.integrators import EquationOfMotion

__all__ = [
    'ModelDeclaration',
    'OpenSeesModel',
    'OpenSeesModelError',
    'load_opensees_model',
]


class OpenSeesModelError(RthsError, ValueError):
    """A model script that cannot be used: the message names the file (and line) and why."""


@dataclass(frozen=True, kw_only=True)
class _Interface:
    node: int
    dof: int


class ModelDeclaration:
    """What a model script declares to rths (the ``rths`` argument of ``build(ops, rths)``)."""

    def __init__(self) -> None:
        self.interface_dof: _Interface | None = None
        self.ground_direction: int | None = None
        self.bed: Specimen | None = None

    def interface(self, *, node: int, dof: int) -> None:
        """The interface DOF: OpenSees node tag and DOF (1-based, as ``ops.fix`` counts)."""
        self.interface_dof = _Interface(node=int(node), dof=int(dof))

    def ground(self, *, direction: int) -> None:
        """The DOF direction (1-based) the ground acceleration moves."""
        self.ground_direction = int(direction)

    def test_bed(
        self, *, mass_kg: float, stiffness_n_per_m: float, damping_n_s_per_m: float = 0.0
    ) -> None:
        """The physical part at the interface (a spring-mass, as the built-in frames' test bed)."""
        self.bed = Specimen(
            mass_kg=float(mass_kg),
            stiffness_n_per_m=float(stiffness_n_per_m),
            damping_n_s_per_m=float(damping_n_s_per_m),
        )


@dataclass(frozen=True, kw_only=True)
class OpenSeesModel:
    """A linear numerical substructure read from an OpenSees model script.

    Attributes:
        path: The script.
        mass: ``M`` on OpenSees's equations (kg, kg m^2).
        damping: ``C``.
        stiffness: ``K``.
        influence: 1 on the equations of the ground's direction.
        interface: The interface DOF's equation.
        test_bed: The declared test bed.
        labels: ``node.dof`` of each equation (its first node and DOF in OpenSees).

    """

    path: Path
    mass: FloatArray
    damping: FloatArray
    stiffness: FloatArray
    influence: FloatArray
    interface: int
    test_bed: Specimen
    labels: tuple[str, ...]

    @property
    def size(self) -> int:
        """Number of equations."""
        return int(self.mass.shape[0])

    def equation(self) -> EquationOfMotion:
        """The equation of motion the loop integrates (the test bed's stiffness in ``K_0``)."""
        return EquationOfMotion(
            mass=self.mass,
            damping=self.damping,
            stiffness=self.stiffness,
            influence=self.influence,
            interface=self.interface,
            interface_stiffness=self.test_bed.stiffness_n_per_m,
            interface_ground_mass=self.test_bed.mass_kg,
        )

    def natural_frequencies_hz(self) -> FloatArray:
        """The undamped natural frequencies of the numerical substructure (Hz, ascending)."""
        from scipy.linalg import eigh

        omega2 = eigh(self.stiffness, self.mass, eigvals_only=True)
        return np.sqrt(np.clip(omega2, 0.0, None)) / (2 * math.pi)


def _openseespy() -> ModuleType:
    try:
        import openseespy.opensees as ops
    except (ImportError, RuntimeError) as err:
        msg = (
            f'OpenSeesPy cannot be imported ({err}); `make setup` installs it and the system '
            'BLAS and LAPACK it needs (apt-get install libblas3 liblapack3)'
        )
        raise OpenSeesModelError(msg) from err
    return ops


def _where(path: Path, err: BaseException) -> str:
    """``FILE:LINE`` of the script's deepest frame in ``err``'s traceback."""
    frames = [f for f in traceback.extract_tb(err.__traceback__) if Path(f.filename) == path]
    return f'{path}:{frames[-1].lineno}' if frames else str(path)


def _run_script(path: Path, ops: ModuleType) -> ModelDeclaration:
    if not path.is_file():
        msg = f'opensees.model: {path} is not a file'
        raise OpenSeesModelError(msg)
    spec = importlib.util.spec_from_file_location(f'rths_opensees_model_{path.stem}', path)
    if spec is None or spec.loader is None:
        msg = f'opensees.model: {path} is not a Python script'
        raise OpenSeesModelError(msg)
    module = importlib.util.module_from_spec(spec)
    declared = ModelDeclaration()
    try:
        spec.loader.exec_module(module)
        build = getattr(module, 'build', None)
        if not callable(build):
            msg = f'opensees.model: {path} defines no build(ops, rths) function'
            raise OpenSeesModelError(msg)
        ops.wipe()
        build(ops, declared)
    except OpenSeesModelError:
        raise
    except Exception as err:
        msg = f'opensees.model: {_where(path, err)}: {type(err).__name__}: {err}'
        raise OpenSeesModelError(msg) from err
    return declared


def _system_matrix(ops: ModuleType, m: float, c: float, k: float) -> FloatArray:
    """``m M + c C + k K`` on OpenSees's equations, as OpenSees assembles it."""
    ops.integrator('GimmeMCK', m, c, k)
    if ops.analyze(1, 0.0) != 0:
        msg = 'OpenSees could not assemble the model (analyze failed)'
        raise OpenSeesModelError(msg)
    n = int(ops.systemSize())
    return np.array(ops.printA('-ret'), dtype=float).reshape(n, n)


def _equations(ops: ModuleType) -> dict[tuple[int, int], int]:
    """The equation of each ``(node, dof)`` (1-based DOF; -1: fixed).

    With constraints by transformation a tied node's ``nodeDOFs`` lists its own free DOFs
    first, then its retained DOFs' equations: its tied DOFs take the retained node's.
    """
    tied: dict[int, dict[int, tuple[int, int]]] = {}
    for node in ops.getConstrainedNodes():
        for retained in ops.getRetainedNodes(node):
            pairs = zip(
                ops.getConstrainedDOFs(node, retained),
                ops.getRetainedDOFs(retained, node),
                strict=True,
            )
            for own, theirs in pairs:
                tied.setdefault(int(node), {})[int(own)] = (int(retained), int(theirs))
    equations: dict[tuple[int, int], int] = {}
    for node in ops.getNodeTags():
        listed = [int(eq) for eq in ops.nodeDOFs(node)]
        ties = tied.get(int(node), {})
        free = [dof for dof in range(1, len(listed) + 1) if dof not in ties]
        for dof, eq in zip(free, listed, strict=False):
            equations[int(node), dof] = eq
    for node, ties in tied.items():
        for own, retained in ties.items():
            equations[node, own] = equations.get(retained, -1)
    return equations


def _checked(declared: ModelDeclaration, path: Path) -> tuple[_Interface, int, Specimen]:
    missing = [
        f'rths.{name}(...)'
        for name, value in (
            ('interface', declared.interface_dof),
            ('ground', declared.ground_direction),
            ('test_bed', declared.bed),
        )
        if value is None
    ]
    if missing:
        msg = f'opensees.model: {path} does not declare {", ".join(missing)}'
        raise OpenSeesModelError(msg)
    assert declared.interface_dof is not None
    assert declared.ground_direction is not None
    assert declared.bed is not None
    return declared.interface_dof, declared.ground_direction, declared.bed


def load_opensees_model(path: Path) -> OpenSeesModel:
    """Build the script's model in OpenSees and read its equation of motion.

    Raises:
        OpenSeesModelError: OpenSeesPy missing, a script that raises (its file and line), a
            declaration missing or naming a node or DOF the model does not have, or a
            singular mass matrix.

    """
    path = Path(path)
    ops = _openseespy()
    interface, direction, bed = _checked(_run_script(path, ops), path)
    if interface.node not in ops.getNodeTags():
        msg = f'opensees.model: {path}: rths.interface: the model has no node {interface.node}'
        raise OpenSeesModelError(msg)
    ops.wipeAnalysis()
    ops.constraints('Transformation')
    ops.numberer('Plain')
    ops.system('FullGeneral')
    ops.algorithm('Linear')
    ops.analysis('Transient')
    mass = _system_matrix(ops, 1.0, 0.0, 0.0)  # numbers the equations
    ndf = len(ops.nodeDOFs(interface.node))
    if not 1 <= interface.dof <= ndf:
        msg = f'opensees.model: {path}: rths.interface: node {interface.node} has DOFs 1-{ndf}'
        raise OpenSeesModelError(msg)
    damping = _system_matrix(ops, 0.0, 1.0, 0.0)
    stiffness = _system_matrix(ops, 0.0, 0.0, 1.0)
    equations = _equations(ops)
    eq = equations.get((interface.node, interface.dof), -1)
    if eq < 0:
        msg = (
            f'opensees.model: {path}: rths.interface: DOF {interface.dof} of node '
            f'{interface.node} is fixed'
        )
        raise OpenSeesModelError(msg)
    influence = np.zeros(mass.shape[0])
    labels: dict[int, str] = {}
    for (node, dof), number in sorted(equations.items()):
        if number >= 0:
            labels.setdefault(number, f'{node}.{dof}')
            if dof == direction:
                influence[number] = 1.0
    ops.wipe()
    if not np.all(np.isfinite(mass)) or np.linalg.cond(mass) > 1e14:
        msg = f'opensees.model: {path}: the mass matrix is singular (a free DOF without mass)'
        raise OpenSeesModelError(msg)
    return OpenSeesModel(
        path=path,
        mass=mass,
        damping=damping,
        stiffness=stiffness,
        influence=influence,
        interface=int(eq),
        test_bed=bed,
        labels=tuple(labels.get(i, f'eq{i}') for i in range(mass.shape[0])),
    )
