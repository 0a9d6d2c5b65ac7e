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
import tempfile
import traceback
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.errors import RthsError
from rths_msgs_py.models.specimen import Specimen
from rths_substructure.dynamics.integrators import EquationOfMotion

__all__ = [
    'ModelDeclaration',
    'OpenSeesAnalysis',
    'OpenSeesModel',
    'OpenSeesModelError',
    'OpenSeesRecord',
    'claim_domain',
    'holds_domain',
    'import_openseespy',
    'last_log_lines',
    'load_opensees_model',
    'run_script',
]


class OpenSeesModelError(RthsError, ValueError):
    """A model script that cannot be used: the message names the file (and line) and why."""


@dataclass(frozen=True, kw_only=True)
class _Interface:
    node: int
    dof: int


@dataclass(frozen=True, kw_only=True)
class OpenSeesRecord:
    """A response the loop records at every step when OpenSees steps the model.

    Attributes:
        name: What it is called in the recording.
        node: A node tag, for its displacement at ``dof`` (1-based); or
        element: an element tag, for component ``component`` of ``ops.eleResponse(element,
            *response)`` (e.g. ``('force',)``: the element's resisting forces, global).
        against: Another record the report plots this one against (a hysteresis), if any.

    """

    name: str
    node: int | None = None
    dof: int = 1
    element: int | None = None
    response: tuple[str, ...] = ('force',)
    component: int = 0
    against: str | None = None


@dataclass(frozen=True, kw_only=True)
class OpenSeesAnalysis:
    """How OpenSees steps the model itself (``structure.integrator: opensees``).

    Attributes:
        integrator: The arguments of ``ops.integrator`` (e.g. ``('Newmark', 0.5, 0.25)``).
        algorithm: The arguments of ``ops.algorithm`` (``('Linear',)``, ``('Newton',)``).
        iterations: The fixed number of iterations of each step (``test FixedNumIter``): a
            step's cost is bounded.

    """

    integrator: tuple[Any, ...]
    algorithm: tuple[Any, ...] = ('Linear',)
    iterations: int = 1


PARTS = ('numerical', 'reference')
"""What a script is asked to build (``rths.part``): the numerical substructure, or the whole
structure with a model of the specimen at the interface (the reference)."""


class ModelDeclaration:
    """What a model script declares to rths (the ``rths`` argument of ``build(ops, rths)``).

    Attributes:
        part: What rths asks the script to build (:data:`PARTS`).
        ground_accel: The ground acceleration per step (m/s^2) when OpenSees is to step the
            model, for a script that applies it itself (``rths.ground(own_pattern=True)``);
            ``None`` when rths only reads the model's matrices.
        dt: The loop step (s) with ``ground_accel``, else ``None``.

    """

    def __init__(
        self,
        *,
        part: str = 'numerical',
        ground_accel: FloatArray | None = None,
        dt: float | None = None,
    ) -> None:
        self.part = part
        self.ground_accel = ground_accel
        self.dt = dt
        self.own_pattern = False
        self.specimen: OpenSeesRecord | None = None
        self.interface_dof: _Interface | None = None
        self.ground_direction: int | None = None
        self.bed: Specimen | None = None
        self.stepping: OpenSeesAnalysis | None = None
        self.records: list[OpenSeesRecord] = []

    def interface(self, *, node: int, dof: int) -> None:
        """The interface DOF: OpenSees node tag and DOF (1-based, as ``ops.fix`` counts)."""
        self.interface_dof = _Interface(node=int(node), dof=int(dof))

    def ground(self, *, direction: int, own_pattern: bool = False) -> None:
        """The DOF direction (1-based) the ground acceleration moves.

        ``own_pattern``: when OpenSees steps the model, the script applies the record itself
        (its own load pattern of ``ground_accel`` at ``dt``: a multi-support excitation, a
        distribution of its own) and rths adds no uniform excitation. ``direction`` still
        gives the influence vector rths's integrators and the command limits use.
        """
        self.ground_direction = int(direction)
        self.own_pattern = bool(own_pattern)

    def test_bed(
        self, *, mass_kg: float, stiffness_n_per_m: float, damping_n_s_per_m: float = 0.0
    ) -> None:
        """The physical part at the interface (a spring-mass, as the built-in frames' test bed)."""
        self.bed = Specimen(
            mass_kg=float(mass_kg),
            stiffness_n_per_m=float(stiffness_n_per_m),
            damping_n_s_per_m=float(damping_n_s_per_m),
        )

    def record(
        self,
        name: str,
        *,
        node: int | None = None,
        dof: int = 1,
        element: int | None = None,
        response: Sequence[str] = ('force',),
        component: int = 0,
        against: str | None = None,
    ) -> None:
        """Record a node's displacement or an element's response at every step (OpenSees steps).

        ``against`` names a record declared before this one: the report plots this record
        against it (the element's force against a drift: its hysteresis).

        Raises:
            OpenSeesModelError: Neither or both of ``node`` and ``element``, a name taken, or
                ``against`` naming no record declared before.

        """
        names = {r.name for r in self.records}
        if (node is None) == (element is None) or name in names:
            msg = f'rths.record({name!r}): give a new name and one of node= or element='
            raise OpenSeesModelError(msg)
        if against is not None and against not in names:
            msg = f'rths.record({name!r}): against={against!r} names no record declared before'
            raise OpenSeesModelError(msg)
        self.records.append(
            OpenSeesRecord(
                name=str(name),
                node=None if node is None else int(node),
                dof=int(dof),
                element=None if element is None else int(element),
                response=tuple(response),
                component=int(component),
                against=against,
            )
        )

    def specimen_force(
        self, *, element: int, response: Sequence[str] = ('force',), component: int = 0
    ) -> None:
        """Where the reference model's specimen force is read (``rths.part == 'reference'``).

        Component ``component`` of ``ops.eleResponse(element, *response)``: the force the
        specimen element carries, as a load cell at the interface would read it.
        """
        self.specimen = OpenSeesRecord(
            name='specimen_force',
            element=int(element),
            response=tuple(response),
            component=int(component),
        )

    def analysis(
        self,
        *,
        integrator: Sequence[Any],
        algorithm: Sequence[Any] = ('Linear',),
        iterations: int = 1,
    ) -> None:
        """How OpenSees steps the model when ``structure.integrator`` is ``opensees``.

        Raises:
            OpenSeesModelError: No integrator named, or fewer than one iteration.

        """
        if not integrator or int(iterations) < 1:
            msg = 'rths.analysis: an integrator and at least one iteration per step'
            raise OpenSeesModelError(msg)
        self.stepping = OpenSeesAnalysis(
            integrator=tuple(integrator), algorithm=tuple(algorithm), iterations=int(iterations)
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
        equation_dofs: ``(node, dof)`` of each equation (the same first node and DOF).
        interface_node: The interface's node tag.
        interface_dof: The interface's DOF at that node (1-based).
        ground_direction: The direction the ground moves (1-based).
        stepping: How OpenSees steps the model itself, if the script says.
        records: The responses recorded at every step when OpenSees steps the model.
        own_pattern: The script applies the ground motion itself when OpenSees steps it.

    """

    path: Path
    mass: FloatArray
    damping: FloatArray
    stiffness: FloatArray
    influence: FloatArray
    interface: int
    test_bed: Specimen
    labels: tuple[str, ...]
    equation_dofs: tuple[tuple[int, int], ...]
    interface_node: int
    interface_dof: int
    ground_direction: int
    stepping: OpenSeesAnalysis | None = None
    records: tuple[OpenSeesRecord, ...] = ()
    own_pattern: bool = False

    @property
    def size(self) -> int:
        """Number of equations."""
        return int(self.mass.shape[0])

    def equation(self) -> EquationOfMotion:
        """The equation of motion rths's integrators step (the test bed's stiffness in ``K_0``).

        Raises:
            OpenSeesModelError: A singular mass matrix (a free DOF without mass): rths's
                integrators need ``M^-1``; OpenSees's own may step such a model.

        """
        if not np.all(np.isfinite(self.mass)) or np.linalg.cond(self.mass) > 1e14:
            msg = (
                f'opensees.model: {self.path}: the mass matrix is singular (a free DOF without '
                'mass): step it with structure.integrator: opensees'
            )
            raise OpenSeesModelError(msg)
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
        """The undamped natural frequencies of the numerical substructure (Hz, ascending).

        DOFs without mass have none (an infinite eigenvalue): the list is then shorter.
        """
        from scipy.linalg import eig, eigh

        try:
            omega2 = eigh(self.stiffness, self.mass, eigvals_only=True)
        except np.linalg.LinAlgError:  # a singular M: the finite eigenvalues of the pencil
            values = eig(self.stiffness, self.mass, right=False)
            omega2 = np.sort(values[np.isfinite(values)].real)
        return np.sqrt(np.clip(omega2, 0.0, None)) / (2 * math.pi)


def import_openseespy() -> ModuleType:
    """``openseespy.opensees``, or why it cannot be imported and how to install it."""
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


def run_script(
    path: Path,
    ops: ModuleType,
    *,
    log: Path | None = None,
    part: str = 'numerical',
    ground_accel: FloatArray | None = None,
    dt: float | None = None,
) -> ModelDeclaration:
    """Run the script's ``build`` in OpenSees's emptied domain.

    An error names the file and line, and OpenSees's last words from ``log`` if given.
    """
    if not path.is_file():
        msg = f'opensees.model: {path} is not a file'
        raise OpenSeesModelError(msg)
    spec = importlib.util.spec_from_file_location(f'rths_opensees_model_{path.stem}', path)
    if spec is None or spec.loader is None:
        msg = f'opensees.model: {path} is not a Python script'
        raise OpenSeesModelError(msg)
    module = importlib.util.module_from_spec(spec)
    declared = ModelDeclaration(part=part, ground_accel=ground_accel, dt=dt)
    try:
        spec.loader.exec_module(module)
        build = getattr(module, 'build', None)
        if not callable(build):
            msg = f'opensees.model: {path} defines no build(ops, rths) function'
            raise OpenSeesModelError(msg)
        ops.wipe()
        _DOMAIN[0] = None  # a stepper of the model OpenSees held is gone with it
        build(ops, declared)
    except OpenSeesModelError:
        raise
    except Exception as err:
        said = last_log_lines(log) if log is not None else ''
        msg = f'opensees.model: {_where(path, err)}: {type(err).__name__}: {err}' + (
            f' (OpenSees: {said})' if said else ''
        )
        raise OpenSeesModelError(msg) from err
    return declared


def _quiet_log(ops: ModuleType) -> Path:
    """A file for OpenSees's messages, not echoed: loading a model keeps the console clean."""
    log = Path(tempfile.mkstemp(prefix='rths-opensees-load-', suffix='.log')[1])
    ops.logFile(str(log), '-noEcho')
    return log


def _system_matrix(ops: ModuleType, m: float, c: float, k: float) -> FloatArray:
    """``m M + c C + k K`` on OpenSees's equations, as OpenSees assembles it.

    The assembled matrix is kept when only its solve fails (a singular ``M``: DOFs without
    mass, which OpenSees's own integrators may step).
    """
    ops.integrator('GimmeMCK', m, c, k)
    ops.analyze(1, 0.0)
    n = int(ops.systemSize())
    matrix = np.array(ops.printA('-ret'), dtype=float) if n else np.empty(0)
    if n == 0 or matrix.size != n * n or not np.all(np.isfinite(matrix)):
        msg = 'OpenSees could not assemble the model (no equations, or a non-finite matrix)'
        raise OpenSeesModelError(msg)
    return matrix.reshape(n, n)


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


def load_opensees_model(path: Path, *, part: str = 'numerical') -> OpenSeesModel:
    """Build the script's model in OpenSees and read its equation of motion.

    ``part`` is what the script is asked to build (``rths.part``, :data:`PARTS`).

    Raises:
        OpenSeesModelError: OpenSeesPy missing, a script that raises (its file and line), or
            a declaration missing or naming a node or DOF the model does not have.

    """
    path = Path(path)
    ops = import_openseespy()
    log = _quiet_log(ops)
    try:
        return _read_model(path, ops, log, part=part)
    finally:
        log.unlink(missing_ok=True)


def _read_model(path: Path, ops: ModuleType, log: Path, *, part: str) -> OpenSeesModel:
    """:func:`load_opensees_model` once OpenSees's messages go to ``log``."""
    declared = run_script(path, ops, log=log, part=part)
    interface, direction, bed = _checked(declared, path)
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
    owners: dict[int, tuple[int, int]] = {}
    for (node, dof), number in sorted(equations.items()):
        if number >= 0:
            owners.setdefault(number, (node, dof))
            if dof == direction:
                influence[number] = 1.0
    if len(owners) != mass.shape[0]:
        msg = f'opensees.model: {path}: an equation that belongs to no node DOF'
        raise OpenSeesModelError(msg)
    ops.wipe()
    return OpenSeesModel(
        path=path,
        mass=mass,
        damping=damping,
        stiffness=stiffness,
        influence=influence,
        interface=int(eq),
        test_bed=bed,
        labels=tuple(f'{owners[i][0]}.{owners[i][1]}' for i in range(mass.shape[0])),
        equation_dofs=tuple(owners[i] for i in range(mass.shape[0])),
        interface_node=interface.node,
        interface_dof=interface.dof,
        ground_direction=direction,
        stepping=declared.stepping,
        records=tuple(declared.records),
        own_pattern=declared.own_pattern,
    )


def last_log_lines(path: Path, count: int = 3) -> str:
    """OpenSees's last messages in its log file, on one line."""
    try:
        lines = [line.strip() for line in path.read_text(errors='replace').splitlines()]
    except OSError:
        return ''
    return ' / '.join([line for line in lines if line][-count:])


_DOMAIN: list[object] = [None]
"""What holds the model in OpenSees's one domain of this process (``None``: a fresh build)."""


def claim_domain(owner: object) -> None:
    """Record ``owner`` as what the model just built in OpenSees's domain belongs to."""
    _DOMAIN[0] = owner


def holds_domain(owner: object) -> bool:
    """Whether OpenSees's domain still holds the model ``owner`` built (none built since)."""
    return _DOMAIN[0] is owner
