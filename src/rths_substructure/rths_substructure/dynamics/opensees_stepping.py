"""OpenSees stepping a numerical substructure itself, and its reference from OpenSees.

:class:`OpenSeesStepper` runs one ``analyze`` per loop step of a model read by
:mod:`rths_substructure.dynamics.opensees_model` (``structure.integrator: opensees``,
``partitioned.integrator: opensees``); :func:`opensees_reference` steps the script's whole
structure, its specimen modelled (``opensees.reference: model``).
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path
from types import ModuleType

import numpy as np

from rths_msgs_py.arrays import FloatArray
from rths_substructure.dynamics.integrators import IntegrationError
from rths_substructure.dynamics.opensees_model import (
    OpenSeesAnalysis,
    OpenSeesModel,
    OpenSeesModelError,
    OpenSeesRecord,
    claim_domain,
    holds_domain,
    import_openseespy,
    last_log_lines,
    run_script,
)

__all__ = ['OpenSeesStepper', 'opensees_reference']


class OpenSeesStepper:
    """The numerical substructure stepped by OpenSees itself, one analysis step per loop step.

    Each step ``k`` imposes the interface's displacement ``d_k``; its measured force ``r_k``
    closes the step, and one ``analyze`` gives ``d_{k+1}`` with the declared integrator and a
    fixed number of iterations. The force enters in operator-splitting form: a linear spring of
    the test bed's stiffness ``k_0`` is added at the interface (to a fixed node of its own),
    and the interface load is ``-(r_k - k_0 d_k) - m a_g``, so that an implicit integrator
    carries the test bed's stiffness implicitly and only the measured force's departure from
    it a step late. The ground moves the model through a uniform excitation of the record.

    With ``held=True`` the inputs are zero-order holds, as the vRTHS benchmark's exact
    discretisation takes them: the force passed at step ``k`` acts over the next interval and
    the ground acceleration ``a_k`` over interval ``k``. OpenSees's integrators take loads at
    the steps, so each step's load is the mean of the two holds that meet there (the force
    passed now and at the step before; ``(a_k + a_{k+1}) / 2``), no spring is added and the
    force is applied as it is. A held input then acts at the time the exact discretisation
    puts it, and the two differ by the integrator's own error.

    Raises:
        OpenSeesModelError: The model declares no analysis, or its build fails.

    """

    def __init__(
        self,
        model: OpenSeesModel,
        *,
        ground_accel: FloatArray,
        rate_hz: float,
        held: bool = False,
    ) -> None:
        if model.stepping is None:
            msg = (
                f'structure.integrator: opensees needs the model to say how to step it: '
                f'{model.path} calls no rths.analysis(integrator=...)'
            )
            raise OpenSeesModelError(msg)
        self._ops = ops = import_openseespy()
        self._model = model
        self._ground = np.asarray(ground_accel, dtype=float)
        if held:  # the held accelerations' value at each step: the mean of the two holds
            self._ground = 0.5 * (self._ground + np.concatenate([[0.0], self._ground[:-1]]))
        self._held = held
        self._last_force = 0.0
        self._dt = 1.0 / rate_hz
        self._rate_hz = rate_hz
        self._log = Path(tempfile.mkstemp(prefix='rths-opensees-', suffix='.log')[1])
        ops.logFile(str(self._log))  # OpenSees's messages: in the process's log and here
        run_script(model.path, ops, ground_accel=self._ground, dt=self._dt)
        claim_domain(self)
        node, dof, bed = model.interface_node, model.interface_dof, model.test_bed
        self._k0 = 0.0 if held else bed.stiffness_n_per_m
        ndf = int(ops.getNDF(node)[0])
        tags = _free_tags(ops)
        if not held:
            anchor = max(ops.getNodeTags()) + 1
            ops.node(anchor, *ops.nodeCoord(node))
            ops.fix(anchor, *([1] * ndf))
            ops.uniaxialMaterial('Elastic', tags['material'], self._k0)
            ops.element('zeroLength', tags['element'], anchor, node, '-mat', tags['material'],
                        '-dir', dof)  # fmt: skip
        if not model.own_pattern:
            _uniform_excitation(ops, tags, model.ground_direction, dt=self._dt, ground=self._ground)
        ops.timeSeries('Constant', tags['series'] + 1)
        ops.pattern('Plain', tags['pattern'] + 1, tags['series'] + 1)
        ops.load(node, *[0.0] * ndf)
        ops.parameter(tags['parameter'], 'loadPattern', tags['pattern'] + 1, 'loadAtNode', node,
                      dof)  # fmt: skip
        self._parameter = tags['parameter']
        _transient_analysis(ops, model.stepping)
        self._node, self._dof = node, dof
        self._d = 0.0
        self.step = 0

    @property
    def steps(self) -> int:
        """Steps of the test."""
        return int(self._ground.size)

    @property
    def rate_hz(self) -> float:
        """The loop rate."""
        return self._rate_hz

    @property
    def target(self) -> float:
        """The interface displacement to impose at the current step (m)."""
        return self._d

    @property
    def floors(self) -> FloatArray:
        """The displacement of each equation's DOF at the current step (m, rad)."""
        ops = self._ops
        return np.array([ops.nodeDisp(node, dof) for node, dof in self._model.equation_dofs])

    def desired(self) -> float:
        """The interface displacement to impose at the current step (m): :attr:`target`."""
        return self.target

    def advance(self, force: float) -> float:
        """Close the current step with its measured force; return the next step's displacement.

        Raises:
            IntegrationError: OpenSees's analysis step failed (its message), or the state
                became non-finite.
            OpenSeesModelError: Another OpenSees model was built in this process meanwhile.

        """
        ops = self._ops
        if not holds_domain(self):
            msg = 'another OpenSees model was built in this process; this one is gone'
            raise OpenSeesModelError(msg)
        k = self.step
        ground = float(self._ground[k + 1]) if k + 1 < self._ground.size else 0.0
        if self._held:
            applied, self._last_force = 0.5 * (self._last_force + force), force
        else:
            applied = force - self._k0 * self._d
        load = -applied - self._model.test_bed.mass_kg * ground
        ops.updateParameter(self._parameter, load)
        if ops.analyze(1, self._dt) != 0:
            said = last_log_lines(self._log)
            msg = f'OpenSees could not complete step {k} of {self._model.path}: analyze failed' + (
                f': {said}' if said else ''
            )
            raise IntegrationError(msg)
        d = float(ops.nodeDisp(self._node, self._dof))
        if not math.isfinite(d):
            msg = f'the OpenSees model became non-finite at step {k}'
            raise IntegrationError(msg)
        self._d = d
        self.step = k + 1
        return d

    def responses(self) -> dict[str, float]:
        """Each declared record at the current step's state (``{}``: none declared)."""
        return {record.name: self._response(record) for record in self._model.records}

    def _response(self, record: OpenSeesRecord) -> float:
        ops = self._ops
        if record.node is not None:
            return float(ops.nodeDisp(record.node, record.dof))
        return _element_response(ops, record)


def _uniform_excitation(
    ops: ModuleType, tags: dict[str, int], direction: int, *, dt: float, ground: FloatArray
) -> None:
    """The record as a uniform excitation in ``direction`` (its own time series)."""
    ops.timeSeries('Path', tags['series'], '-dt', dt, '-values', *ground)
    ops.pattern('UniformExcitation', tags['pattern'], direction, '-accel', tags['series'])


def _transient_analysis(ops: ModuleType, stepping: OpenSeesAnalysis) -> None:
    """The declared transient analysis, a fixed number of iterations a step."""
    ops.constraints('Transformation')
    ops.numberer('RCM')
    ops.system('UmfPack')
    ops.test('FixedNumIter', stepping.iterations)
    ops.algorithm(*stepping.algorithm)
    ops.integrator(*stepping.integrator)
    ops.analysis('Transient')


def _free_tags(ops: ModuleType) -> dict[str, int]:
    """Tags above the script's own for what rths adds to the model."""
    element = max(ops.getEleTags(), default=0) + 1
    return {'material': 990001, 'element': element, 'series': 990001, 'pattern': 990001,
            'parameter': 990001}  # fmt: skip


def _element_response(ops: ModuleType, record: OpenSeesRecord) -> float:
    values = ops.eleResponse(record.element, *record.response)
    return float(values[record.component]) if len(values) > record.component else math.nan


def opensees_reference(
    model: OpenSeesModel, *, ground_accel: FloatArray, rate_hz: float
) -> tuple[FloatArray, FloatArray]:
    """The reference simulated by OpenSees: the script's whole structure under the record.

    The script is built with ``rths.part == 'reference'`` (the specimen modelled at the
    interface, its force declared with ``rths.specimen_force``) and stepped with its declared
    analysis under the ground motion alone. Returns the interface displacement and the
    specimen's force at each step (before that step's analysis: the state at step ``k``).

    Raises:
        OpenSeesModelError: The script declares no analysis or no specimen force for its
            reference, or its build fails.
        IntegrationError: An analysis step failed (OpenSees's message).

    """
    ops = import_openseespy()
    log = Path(tempfile.mkstemp(prefix='rths-opensees-reference-', suffix='.log')[1])
    ops.logFile(str(log))
    try:
        dt = 1.0 / rate_hz
        ground = np.asarray(ground_accel, dtype=float)
        declared = run_script(
            model.path, ops, log=log, part='reference', ground_accel=ground, dt=dt
        )
        if declared.stepping is None or declared.specimen is None:
            msg = (
                f'opensees.reference: model: {model.path} must declare rths.analysis(...) and, '
                "when rths.part == 'reference', rths.specimen_force(...)"
            )
            raise OpenSeesModelError(msg)
        tags = _free_tags(ops)
        if not declared.own_pattern:
            _uniform_excitation(ops, tags, model.ground_direction, dt=dt, ground=ground)
        _transient_analysis(ops, declared.stepping)
        displacement = np.empty(ground.size)
        force = np.empty(ground.size)
        for k in range(ground.size):
            displacement[k] = ops.nodeDisp(model.interface_node, model.interface_dof)
            force[k] = _element_response(ops, declared.specimen)
            if k + 1 < ground.size and ops.analyze(1, dt) != 0:
                said = last_log_lines(log)
                msg = (
                    f'OpenSees could not complete step {k} of the reference of {model.path}: '
                    'analyze failed' + (f': {said}' if said else '')
                )
                raise IntegrationError(msg)
        return displacement, force
    finally:
        log.unlink(missing_ok=True)
