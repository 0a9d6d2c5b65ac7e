"""The compensator node's parameters and how they build the core (no rclpy).

The node's own parameters (the loop rate, the recorders it waits for, the switch) are listed
here; the ``type`` parameter and every design parameter come from the compensator registry
(:mod:`rths_compensator.registry`), so a registered type's parameters are the node's.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from rths_compensator.compensators.rodeac_channels import RODEAC_TYPE, read_rodeac_design
from rths_compensator.design.compensator_design import (
    CompensatorDesign,
    CompensatorError,
    check_gain_limit,
    check_improvement,
    suggested_limit,
)
from rths_compensator.design.decentralised import DECENTRALISED_TYPE, read_decentralised_design
from rths_compensator.design.mimo_fir import MIMO_FIR_TYPE, read_mimo_design
from rths_compensator.registry import (
    CompensatorSpec,
    build_design,
    parameter_specs,
    type_names,
    validate_parameters,
)
from rths_compensator.runtime.channel_switching import ChannelDesign, ChannelSwitchingCompensator
from rths_compensator.runtime.retuning import RetuningCompensator
from rths_compensator.runtime.switching import SwitchingCompensator
from rths_msgs_py.files import read_mapping, resolve_path
from rths_msgs_py.params import (
    EXPECTED_RECORDERS,
    LOOP_RATE,
    SAMPLING,
    ParameterSpec,
    resolve,
)
from rths_msgs_py.runtime.realtime import REALTIME_PARAMETERS

GAIN_LIMIT = ParameterSpec(
    name='gain_limit',
    default=1000.0,
    description=(
        "The node's guard: a design whose gain |G(f)| exceeds it anywhere is refused, at start "
        'and at a switch (0: no limit; raise it explicitly for a design that needs more).'
    ),
    min_value=0.0,
)
"""The compensator node's guard on a design's peak gain (docs/methods.md, The node's guard)."""
AS_GIVEN: dict[str, float] = {GAIN_LIMIT.name: 0.0}
"""Node values for a study that judges each design as given (in process there is no guard)."""

NODE_PARAMETERS: tuple[ParameterSpec, ...] = (
    LOOP_RATE,
    SAMPLING,  # the actuator's: a feedback design needs the measurement of its own tick
    EXPECTED_RECORDERS,
    *REALTIME_PARAMETERS,
    GAIN_LIMIT,
    ParameterSpec(
        name='switch.blend_s',
        default=0.1,
        description="A run-time switch fades the old and new commands' difference over this (s).",
        read_only=True,
        min_value=0.0,
        max_value=10.0,
    ),
    ParameterSpec(
        name='adaptive.freeze',
        default=False,
        description=(
            'Adaptive FIR: no re-identification while true (the running design stays); '
            'settable while the test runs.'
        ),
    ),
    ParameterSpec(
        name='adaptive.wait_for_design',
        default=True,
        description=(
            'Adaptive FIR: at the switching step (adapt_apply_s after the window), wait for a '
            'redesign still being made (lock-step: the in-process numbers); false: take it up '
            'at the first step after it is made (real time: the loop never waits).'
        ),
    ),
    ParameterSpec(
        name='adaptive.min_gap_s',
        default=0.0,
        description=(
            'Adaptive FIR: at least this long between two switches to a redesign (the rate '
            'limit; 0: one per adapt_interval_s at most); settable while the test runs.'
        ),
        min_value=0.0,
        max_value=3600.0,
    ),
    ParameterSpec(
        name='channels',
        default=1,
        description=(
            'Actuators the loop messages carry: 1, the single-actuator loop; more, a multi-axial '
            'test (a joint per actuator), whose commands are the targets (type none) or those '
            'of the compensator of mimo.design_file.'
        ),
        read_only=True,
        min_value=1,
        max_value=16,
    ),
    ParameterSpec(
        name='mimo.design_file',
        default='',
        description=(
            'A multi-axial test: the design file that turns the targets into the commands, a '
            'MIMO FIR (type mimo_fir) or a feedforward SISO design per actuator (type '
            'decentralised; rths marths --graph writes both), empty for none; a new one while '
            'the test runs is switched to at the next step without a bump.'
        ),
        path=True,
    ),
    ParameterSpec(
        name='switch.history_s',
        default=4.0,
        description='Input history a new design is warmed up on at a switch (s).',
        read_only=True,
        min_value=0.0,
        max_value=600.0,
    ),
)
"""The node's own parameters (not a compensator type's)."""
_OWN_NAMES = frozenset(spec.name for spec in NODE_PARAMETERS)
RETUNING_CONTROLS = frozenset({'adaptive.freeze', 'adaptive.min_gap_s', 'adaptive.wait_for_design'})
"""Node parameters that steer the adaptive FIR without a new design."""


def node_parameters() -> tuple[ParameterSpec, ...]:
    """Every parameter the node declares: its own, ``type``, and every registered type's."""
    kind = ParameterSpec(
        name='type',
        default='none',
        description='Active compensator type.',
        choices_from=type_names,
    )
    return (*NODE_PARAMETERS, kind, *parameter_specs())


def spec_from_parameters(given: Mapping[str, Any]) -> tuple[CompensatorSpec, float]:
    """The compensator specification and loop rate the parameter values describe.

    Raises:
        ParameterError: A refused value.
        CompensatorError: A refused combination for the active type.

    """
    values = resolve(node_parameters(), given)
    rate = float(values['loop_rate_hz'])
    check_channels(values)
    own = {spec.name for spec in NODE_PARAMETERS} | {'type'}
    design_values = {k: v for k, v in values.items() if k not in own}
    validate_parameters(design_values, rate_hz=rate)  # every type's cross-parameter checks
    return CompensatorSpec.of(str(values['type']), **design_values), rate


def check_channels(values: Mapping[str, Any]) -> None:
    """Refuse a multi-axial test with a single-actuator type, or a MIMO FIR for one actuator.

    Raises:
        CompensatorError: ``channels`` above 1 with a ``type`` other than ``none`` (a type
            of the registry compensates one actuator), or ``mimo.design_file`` with one.

    """
    channels = int(values.get('channels', 1))
    if channels > 1 and str(values.get('type', 'none')) != 'none':
        msg = (
            f'type: {values["type"]} compensates one actuator; a test of {channels} (channels) '
            'runs type none or the design file of mimo.design_file (a MIMO FIR, or a SISO '
            'design per actuator)'
        )
        raise CompensatorError(msg)
    if channels == 1 and values.get('mimo.design_file'):
        msg = 'mimo.design_file: a MIMO FIR needs a multi-axial test (channels above 1)'
        raise CompensatorError(msg)


CHANNEL_DESIGN_TYPES = (MIMO_FIR_TYPE, DECENTRALISED_TYPE, RODEAC_TYPE)
"""The types of a multi-axial test's design file (``mimo.design_file``)."""
CHANNEL_RUN_TIME_PARAMETERS = frozenset({'mimo.design_file'})
"""What a multi-axial test's compensator may change while it runs: its design file."""


def channel_design_from_parameters(
    given: Mapping[str, Any], *, base_dir: Path | None = None
) -> ChannelDesign:
    """A multi-axial test's compensator from ``mimo.design_file``, with its summary.

    The file is a MIMO FIR's (``type: mimo_fir``), a SISO design per actuator's
    (``type: decentralised``, :mod:`rths_compensator.design.decentralised`) or RoDeAC's loops,
    alone or before a MIMO FIR (``type: rodeac``,
    :mod:`rths_compensator.compensators.rodeac_channels`); no file: the commands are the
    targets. A design whose gain exceeds ``gain_limit`` is refused (a MIMO
    FIR's largest singular value, each SISO design's ``|G|``), at start and at a switch alike.

    Raises:
        ParameterError: A refused value.
        CompensatorError: A refused combination (:func:`check_channels`), a decentralised file
            that cannot be used (the field named), a gain above the limit.
        MimoFirError: A MIMO FIR design file that cannot be used (the field named), for
            another rate or another number of actuators, or a gain above the limit.

    """
    values = resolve(NODE_PARAMETERS, {k: v for k, v in given.items() if k in _OWN_NAMES})
    check_channels(given)
    channels = int(values['channels'])
    raw = str(values['mimo.design_file'])
    if not raw:
        return ChannelDesign(summary={'type': 'none', 'channels': channels})
    path = resolve_path(raw, base_dir)
    rate = float(values['loop_rate_hz'])
    limit = float(values['gain_limit'])
    summary: dict[str, Any] = {'channels': channels, 'design_file': raw}
    doc = read_mapping(
        path,
        error=CompensatorError,
        missing='mimo.design_file: no such file: {path}',
        shape=f'a design file of type {", ".join(CHANNEL_DESIGN_TYPES)}',
    )
    kind = doc.get('type')
    if kind not in CHANNEL_DESIGN_TYPES:
        msg = f'{path}: type: expected one of {", ".join(CHANNEL_DESIGN_TYPES)}, got {kind!r}'
        raise CompensatorError(msg)
    if kind == RODEAC_TYPE:
        rodeac = read_rodeac_design(path, rate_hz=rate, channels=channels, doc=doc)
        if limit > 0 and (peak := rodeac.peak_gain()) > limit:
            msg = (
                f'{path}: rodeac: the start gain reaches {peak:.4g}, above gain_limit '
                f'{limit:g}; refused. Set gain_limit to {suggested_limit(peak)} or more (0: no '
                'limit) to run it'
            )
            raise CompensatorError(msg)
        return ChannelDesign(
            adaptive=rodeac,
            summary={
                'type': RODEAC_TYPE if rodeac.mimo is None else 'mimo_fir_adaptive',
                **summary,
                'calibration': rodeac.calibration.source,
                **({} if rodeac.mimo is None else {'fc_hz': rodeac.mimo.fc_hz}),
            },
        )
    if kind == DECENTRALISED_TYPE:
        siso = read_decentralised_design(
            path,
            rate_hz=rate,
            channels=channels,
            known_types=type_names(),
            doc=doc,
            build=lambda kind, given, base: build_design(
                CompensatorSpec.of(kind, **given), rate_hz=rate, base_dir=base
            ),
        )
        for i, design in enumerate(siso, start=1):
            if limit > 0:
                try:
                    check_gain_limit(design, limit)
                except CompensatorError as err:
                    msg = f'{path}: channel {i}: {err}'
                    raise CompensatorError(msg) from None
        fc = {design.parameters.get('fc_hz') for design in siso}
        return ChannelDesign(
            siso=siso,
            summary={
                'type': DECENTRALISED_TYPE,
                **summary,
                'channel_types': [design.type for design in siso],
                **({'fc_hz': fc.pop()} if len(fc) == 1 and None not in fc else {}),
            },
        )
    mimo = read_mimo_design(path, rate_hz=rate, channels=channels, doc=doc)
    if limit > 0:
        mimo.check_gain_limit(limit)
    return ChannelDesign(
        mimo=mimo,
        summary={
            'type': MIMO_FIR_TYPE,
            **summary,
            'n_taps': int(mimo.taps.shape[0]),
            'fc_hz': mimo.fc_hz,
        },
    )


def channel_compensator(
    given: Mapping[str, Any], design: ChannelDesign
) -> ChannelSwitchingCompensator:
    """The running multi-axial compensator, its history and blend from ``given``.

    Raises:
        ParameterError: A refused value.

    """
    values = resolve(NODE_PARAMETERS, {k: v for k, v in given.items() if k in _OWN_NAMES})
    rate_hz = float(values['loop_rate_hz'])
    return ChannelSwitchingCompensator(
        design,
        channels=int(values['channels']),
        history_steps=round(float(values['switch.history_s']) * rate_hz),
        blend_steps=round(float(values['switch.blend_s']) * rate_hz),
    )


def check_parameters(given: Mapping[str, Any], *, base_dir: Path | None = None) -> CompensatorSpec:
    """Check the parameter values without designing; the active type's specification.

    Each value is checked, each type's cross-parameter checks are run, and every file the
    values name must be there.

    What only the design can tell (an infeasible problem, a gain above ``gain_limit``) is
    found when the design is made (:func:`design_from_parameters`).

    Raises:
        ParameterError: A refused value.
        CompensatorError: A refused combination, or a file that is not there.
        MimoFirError: A MIMO FIR design file that cannot be used.

    """
    spec, _rate_hz = spec_from_parameters(given)
    for param in node_parameters():
        raw = str(given.get(param.name, '') or '')
        if not param.path or not raw:
            continue
        path = resolve_path(raw, base_dir)
        if not path.is_file():
            msg = f'{param.name}: no such file: {path}'
            raise CompensatorError(msg)
    channel_design_from_parameters(given, base_dir=base_dir)  # a multi-axial test's design
    return spec


def design_from_parameters(
    given: Mapping[str, Any], *, base_dir: Path | None = None
) -> CompensatorDesign:
    """Build the design the parameter values describe, within the node's ``gain_limit``.

    Raises:
        ParameterError: A refused value.
        CompensatorError: A design that cannot be made, one the model predicts to track worse
            than no compensation (:func:`check_improvement`), one above ``gain_limit``, or a
            feedback design under a sampling that would feed it a stale measurement.

    """
    spec, rate_hz = spec_from_parameters(given)
    design = build_design(spec, rate_hz=rate_hz, base_dir=base_dir)
    check_improvement(design)
    check_feedback_sampling(design, str(given.get('sampling', SAMPLING.default)))
    limit = float(given.get('gain_limit', GAIN_LIMIT.default))
    if limit:
        check_gain_limit(design, limit)
    return design


def check_feedback_sampling(design: CompensatorDesign, sampling: str) -> None:
    """Refuse a feedback design under ``tick`` sampling (docs/methods.md, Sampling).

    Command ``k`` is computed before the answer to it arrives, so a feedback design reads the
    measurement of step ``k - 1``: under ``end_of_hold`` that is the displacement at tick ``k``,
    the freshest a controller has; under ``tick`` it is the displacement at tick ``k - 1``, one
    sample older than a lab controller's.

    Raises:
        CompensatorError: A feedback design with ``sampling: tick``.

    """
    if design.has_feedback and sampling == 'tick':
        msg = (
            f'{design.type}: a feedback compensator needs sampling: end_of_hold (under tick it '
            'would read the displacement one sample older than a lab controller does); set '
            "sampling: end_of_hold under /** and report in the paper's convention with "
            'rths analyze --sampling tick'
        )
        raise CompensatorError(msg)


def running_compensator(
    given: Mapping[str, Any], design: CompensatorDesign, **hooks: Any
) -> RetuningCompensator:
    """The running compensator the node runs for ``design`` under its parameter values.

    The switch's history and blend, the gain limit and the adaptive FIR's controls come from
    ``given`` (defaults filled in); ``hooks`` are :class:`RetuningCompensator`'s designer and
    callbacks. The in-process run makes the same object, so both run the same arithmetic.

    Raises:
        ParameterError: A refused value.

    """
    values = resolve(NODE_PARAMETERS, {k: v for k, v in given.items() if k in _OWN_NAMES})
    rate_hz = float(values['loop_rate_hz'])
    return RetuningCompensator(
        SwitchingCompensator(
            design,
            history_steps=round(float(values['switch.history_s']) * rate_hz),
            blend_steps=round(float(values['switch.blend_s']) * rate_hz),
        ),
        gain_limit=float(values['gain_limit']),
        min_gap_s=float(values['adaptive.min_gap_s']),
        frozen=bool(values['adaptive.freeze']),
        wait_for_design=bool(values['adaptive.wait_for_design']),
        **hooks,
    )
