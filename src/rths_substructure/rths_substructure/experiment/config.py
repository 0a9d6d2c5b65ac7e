"""An experiment's configuration: a standard ROS 2 parameters file, checked before anything runs.

The file is the one every node reads with ``--ros-args --params-file``: a section per node
(``substructure``, ``compensator``, ``actuator_sim``, ``recorder``) with ``ros__parameters``,
and optionally ``/**`` for parameters shared by all nodes (``loop_rate_hz``). Nested keys are
the dotted parameter names (``signal: {peak_m: ...}`` is ``signal.peak_m``).

:func:`load_experiment` checks every section with the same code the nodes run, so a bad file is
refused with the field's name before any process starts, and nothing is half-run.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, TypeVar

from rths_actuator_sim.multi_axial import MarthsTestBed
from rths_actuator_sim.parameters import MARTHS_PLANT, build_actuator, build_simulator
from rths_actuator_sim.parameters import PARAMETERS as ACTUATOR_PARAMETERS
from rths_actuator_sim.simulator import ActuatorSimulator
from rths_compensator.design.compensator_design import CompensatorDesign
from rths_compensator.parameters import (
    check_parameters,
    design_from_parameters,
    running_compensator,
)
from rths_compensator.parameters import node_parameters as compensator_parameters
from rths_msgs_py.errors import RthsError
from rths_msgs_py.files import read_mapping
from rths_msgs_py.params import ParameterSpec, ParameterValue, resolve
from rths_substructure.experiment.command_limits import derived_command_limits
from rths_substructure.experiment.in_process import LoopRecord, run_structure, run_tracking
from rths_substructure.parameters import PARAMETERS as SUBSTRUCTURE_PARAMETERS
from rths_substructure.plans import MarthsPlan, SignalPlan, TestPlan, plan_test
from rths_substructure.recording.parameters import RECORDER_PARAMETERS


def node_parameters() -> dict[str, tuple[ParameterSpec, ...]]:
    """Each node's declared parameters (the compensator's from the registry, as it is now)."""
    return {
        'substructure': SUBSTRUCTURE_PARAMETERS,
        'compensator': compensator_parameters(),
        'actuator_sim': ACTUATOR_PARAMETERS,
        'recorder': RECORDER_PARAMETERS,
    }


WILDCARD = '/**'
TOOL_SECTION = 'rths'
"""A section for the rths tool itself (e.g. a characterisation campaign); no node reads it."""
T = TypeVar('T')
LAUNCHER_SET = {
    'recorder': ('output',),
    'substructure': ('expected_recorders',),
    'compensator': ('expected_recorders',),
    'actuator_sim': ('expected_recorders',),
}


class ExperimentError(RthsError, ValueError):
    """A refused experiment file; the message names the file and the field."""


@dataclass(frozen=True, kw_only=True)
class Experiment:
    """A checked experiment: each node's parameter values and the cores they build."""

    path: Path
    parameters: dict[str, dict[str, Any]]
    plan: TestPlan
    actuator_core: ActuatorSimulator | MarthsTestBed
    """What the actuator node runs: one simulated actuator, or the maRTHS test bed."""
    tool: dict[str, Any]
    derived: dict[str, dict[str, Any]] = field(default_factory=dict)
    """Parameters the file leaves unset that rths derives from this test (the command limits):
    a run of the test (:meth:`run_in_process`, the node graph) applies them; ``parameters``
    and ``actuator`` are the file's alone, for the studies that vary the test."""
    design: CompensatorDesign | None = field(default=None, repr=False)
    """A design made elsewhere, run instead of the one the parameters describe (a study's
    variant: ``dataclasses.replace(experiment, design=...)``)."""

    @property
    def rate_hz(self) -> float:
        """The loop rate."""
        return self.plan.rate_hz

    @property
    def actuator(self) -> ActuatorSimulator:
        """The simulated actuator of a single-actuator test.

        Raises:
            ExperimentError: A multi-axial test (its actuator is the maRTHS test bed).

        """
        if isinstance(self.actuator_core, MarthsTestBed):
            msg = (
                f'{self.path}: actuator_sim.plant: marths is a multi-axial test bed; this needs '
                'a single-actuator test'
            )
            raise ExperimentError(msg)
        return self.actuator_core

    @cached_property
    def compensator(self) -> CompensatorDesign:
        """The compensator's design, made when first asked for (and then kept).

        :func:`load_experiment` checks the compensator's parameters without designing: a run
        through the node graph leaves the design to the compensator node, so that it is made
        once.

        Raises:
            ExperimentError: A design that cannot be made, as ``FILE: compensator...: reason``.

        """
        if self.design is not None:
            return self.design
        given = self.parameters['compensator']
        return _checked(
            self.path,
            'compensator',
            lambda: design_from_parameters(given, base_dir=self.path.parent),
        )

    @property
    def signal(self) -> SignalPlan:
        """The signal-mode plan.

        Raises:
            ExperimentError: The experiment is in structure mode.

        """
        if not isinstance(self.plan, SignalPlan):
            msg = f'{self.path}: substructure.mode: a signal-mode test is needed here'
            raise ExperimentError(msg)
        return self.plan

    def run_in_process(self, *, whole_record: bool = True) -> LoopRecord:
        """The whole test in this process, with the cores the nodes run (a fresh actuator).

        Through the node graph in lock-step the same test gives the same numbers. A tracking
        test is simulated whole where it can be, unless ``whole_record`` is off
        (:func:`~rths_substructure.experiment.in_process.run_tracking`).
        """
        if isinstance(self.plan, MarthsPlan):
            msg = (
                f'{self.path}: a maRTHS test runs in process with rths marths (the benchmark '
                'loop and its criteria), through the node graph with rths marths --graph'
            )
            raise ExperimentError(msg)
        actuator = build_simulator(
            self.parameters['actuator_sim'] | self.derived.get('actuator_sim', {}),
            base_dir=self.path.parent,
        )
        compensator = running_compensator(self.parameters['compensator'], self.compensator)
        if not isinstance(self.plan, SignalPlan):
            return run_structure(
                self.plan.substructure(), compensator=compensator, actuator=actuator
            )
        return run_tracking(
            self.plan.desired,
            compensator=compensator,
            actuator=actuator,
            rate_hz=self.rate_hz,
            whole_record=whole_record,
        )

    def run_overrides(self) -> dict[str, dict[str, Any]]:
        """What a run's parameters file adds to the experiment file, per node.

        File parameters as absolute paths (nodes start in another folder), and the
        parameters derived from the test (:attr:`derived`).
        """
        out: dict[str, dict[str, Any]] = {n: dict(v) for n, v in self.derived.items() if v}
        for node, specs in node_parameters().items():
            for name in (spec.name for spec in specs if spec.path):
                raw = str(self.parameters[node].get(name, ''))
                if raw and not Path(raw).is_absolute():
                    out.setdefault(node, {})[name] = str((self.path.parent / raw).resolve())
        return out


def _flatten(prefix: str, tree: Mapping[str, Any], out: dict[str, Any]) -> None:
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            _flatten(f'{name}.', value, out)
        else:
            out[name] = value


def _read_document(path: Path) -> Mapping[str, Any]:
    return read_mapping(
        path,
        error=ExperimentError,
        missing='{path}: no such file',
        shape='sections "node_name: ros__parameters: ..."',
    )


def read_tool_section(path: Path) -> dict[str, Any]:
    """The ``rths: ros__parameters:`` section (settings of the rths tool), or ``{}``."""
    body = _read_document(path).get(TOOL_SECTION) or {}
    if not isinstance(body, Mapping) or set(body) - {'ros__parameters'}:
        msg = f'{path}: {TOOL_SECTION}: expected one key "ros__parameters"'
        raise ExperimentError(msg)
    return dict(body.get('ros__parameters') or {})


def _another_kind(doc: Mapping[str, Any]) -> str:
    """What a YAML document with no ``ros__parameters`` section is, if rths wrote it ('' if not).

    A design or model file given where an experiment file goes is named as what it is, with
    where it belongs, rather than refused for its first key.
    """
    if any(isinstance(body, Mapping) and 'ros__parameters' in body for body in doc.values()):
        return ''
    if {'type', 'rate_hz', 'num'} <= set(doc):
        return (
            'it is a compensator design file (rths design writes these); run it from an '
            'experiment file with compensator: type: file and design_file: this file'
        )
    if {'plant', 'identified'} <= set(doc):
        return (
            'it is an identified model file (rths identify writes these); design from it with '
            'an experiment file whose compensator has model_file: this file'
        )
    return ''


def read_parameters_file(path: Path) -> dict[str, dict[str, Any]]:
    """Read a ROS 2 parameters file into ``{node: {dotted_name: value}}`` (``/**`` merged in).

    Raises:
        ExperimentError: Missing file, not YAML, or not in ``node: ros__parameters:`` form.

    """
    doc = _read_document(path)
    other = _another_kind(doc)
    if other:
        msg = f'{path}: not an experiment file (node: ros__parameters: sections): {other}'
        raise ExperimentError(msg)
    sections: dict[str, dict[str, Any]] = {}
    for node, body in doc.items():
        name = str(node).lstrip('/') if node != WILDCARD else WILDCARD
        if not isinstance(body, Mapping) or set(body) != {'ros__parameters'}:
            msg = f'{path}: {node}: expected one key "ros__parameters"'
            raise ExperimentError(msg)
        if name == TOOL_SECTION:
            continue
        if name != WILDCARD and name not in node_parameters():
            msg = f'{path}: {node}: unknown node (known: {", ".join(node_parameters())})'
            raise ExperimentError(msg)
        flat: dict[str, Any] = {}
        _flatten('', body['ros__parameters'] or {}, flat)
        sections[name] = flat
    shared = sections.pop(WILDCARD, {})
    result: dict[str, dict[str, Any]] = {}
    for node, specs in node_parameters().items():
        known = {spec.name for spec in specs}
        merged = {k: v for k, v in shared.items() if k in known} | sections.get(node, {})
        result[node] = merged
    unknown_shared = sorted(
        k for k in shared if not any(k in {s.name for s in sp} for sp in node_parameters().values())
    )
    if unknown_shared:
        msg = f'{path}: /**.{unknown_shared[0]}: no node has this parameter'
        raise ExperimentError(msg)
    return result


def load_experiment(path: Path) -> Experiment:
    """Read and check an experiment file.

    Raises:
        ExperimentError: The first problem found, as ``FILE: node.field: reason``.

    """
    params = read_parameters_file(path)
    for node, fields in LAUNCHER_SET.items():
        for name in fields:
            if name in params[node]:
                msg = f'{path}: {node}.{name}: set by rths run, remove it from the file'
                raise ExperimentError(msg)
    checked: dict[str, dict[str, Any]] = {}
    for node, specs in node_parameters().items():

        def resolved(
            n: str = node, sp: tuple[ParameterSpec, ...] = specs
        ) -> dict[str, ParameterValue]:
            return resolve(sp, params[n])

        checked[node] = _checked(path, node, resolved)
    for shared in ('loop_rate_hz', 'sampling'):  # one value for every node that declares it
        seen = {node: values[shared] for node, values in checked.items() if shared in values}
        if len(set(seen.values())) > 1:
            msg = f'{path}: {shared}: nodes disagree ({seen}); set it once under /**'
            raise ExperimentError(msg)
    base = path.parent
    plan = _checked(path, 'substructure', lambda: plan_test(checked['substructure'], base_dir=base))
    _checked(
        path, 'compensator', lambda: check_parameters(checked['compensator'], base_dir=base)
    )  # the design itself is made when it is first needed (Experiment.compensator)
    derived = {'actuator_sim': derived_command_limits(plan, checked['actuator_sim'])}
    actuator = _checked(
        path, 'actuator_sim', lambda: build_actuator(checked['actuator_sim'], base_dir=base)
    )
    _check_multi_axial(path, plan, actuator, checked['compensator'])
    return Experiment(
        path=path,
        parameters=checked,
        plan=plan,
        actuator_core=actuator,
        tool=read_tool_section(path),
        derived=derived,
    )


def _check_multi_axial(
    path: Path,
    plan: TestPlan,
    actuator: ActuatorSimulator | MarthsTestBed,
    compensator: Mapping[str, Any],
) -> None:
    """A maRTHS test on every node or on none, with one setup and one channel count.

    Raises:
        ExperimentError: The substructure in marths mode without the test bed or the other
            way round, the two setups differing, or the compensator's ``channels`` not the
            actuators'.

    """
    marths = isinstance(plan, MarthsPlan)
    if marths != isinstance(actuator, MarthsTestBed):
        msg = (
            f'{path}: actuator_sim.plant: a maRTHS test (substructure.mode marths) needs plant '
            f'{MARTHS_PLANT}, and plant {MARTHS_PLANT} needs substructure.mode marths'
        )
        raise ExperimentError(msg)
    if (
        isinstance(plan, MarthsPlan)
        and isinstance(actuator, MarthsTestBed)
        and plan.coupler != actuator.coupler
    ):
        msg = (
            f'{path}: actuator_sim.marths.setup_file: another setup than the substructure '
            f'one ({actuator.coupler} against {plan.coupler})'
        )
        raise ExperimentError(msg)
    channels = actuator.channels if isinstance(actuator, MarthsTestBed) else 1
    if int(compensator.get('channels', 1)) != channels:
        msg = (
            f'{path}: compensator.channels: the test has {channels} actuator(s), the compensator '
            f'is set for {compensator.get("channels", 1)}'
        )
        raise ExperimentError(msg)


def require_test(experiment: Experiment) -> None:
    """Refuse a file that names no test for ``rths run`` (it would run a default one in silence).

    Raises:
        ExperimentError: No ``substructure`` section (a campaign file for ``rths identify``,
            for example).

    """
    if 'substructure' in {str(node).lstrip('/') for node in _read_document(experiment.path)}:
        return
    what = (
        'a campaign file (its rths section has identification): run it with rths identify'
        if 'identification' in experiment.tool
        else 'no substructure section, so no test is given'
    )
    msg = f'{experiment.path}: not an experiment file for rths run: {what}'
    raise ExperimentError(msg)


def _checked(path: Path, node: str, build: Callable[[], T]) -> T:
    """Run ``build``; a refusal becomes ``FILE: node.field: reason``."""
    try:
        return build()
    except ValueError as err:
        text = str(err)
        names = {spec.name for spec in node_parameters()[node]}
        field = text.split(':', 1)[0]
        joiner = (
            '.'
            if field in names or field.split('.', 1)[0] in {n.split('.', 1)[0] for n in names}
            else ': '
        )
        msg = f'{path}: {node}{joiner}{text}'
        raise ExperimentError(msg) from None
