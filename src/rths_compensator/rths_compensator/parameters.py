"""The compensator node's parameters and how they build the core (no rclpy)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from rths_compensator.design.compensators import (
    COMPENSATOR_TYPES,
    DISCRETISATIONS,
    CompensatorDesign,
    CompensatorSpec,
    build_design,
)
from rths_compensator.design.fir_problem import DEFAULT_EPSILON, SCHEMES
from rths_msgs_py.params import (
    EXPECTED_RECORDERS,
    LOOP_RATE,
    ParameterError,
    ParameterSpec,
    resolve,
)

PARAMETERS: tuple[ParameterSpec, ...] = (
    LOOP_RATE,
    EXPECTED_RECORDERS,
    ParameterSpec(
        name='switch.blend_s',
        default=0.1,
        description="A run-time switch fades the old and new commands' difference over this (s).",
        read_only=True,
        min_value=0.0,
        max_value=10.0,
    ),
    ParameterSpec(
        name='switch.history_s',
        default=4.0,
        description='Input history a new design is warmed up on at a switch (s).',
        read_only=True,
        min_value=0.0,
        max_value=600.0,
    ),
    ParameterSpec(
        name='type',
        default='none',
        description='Active compensator type.',
        choices=COMPENSATOR_TYPES,
    ),
    ParameterSpec(
        name='model_file',
        default='',
        description='Identified ARX model file (fir, npz_ignore, zpetc, zmetc).',
    ),
    ParameterSpec(
        name='design_file',
        default='',
        description='Design file written by rths design (type file).',
    ),
    ParameterSpec(
        name='scheme', default='ls', description='FIR scheme (Eqs. 10-11).', choices=SCHEMES
    ),
    ParameterSpec(
        name='n_taps', default=200, description='FIR parameters n.', min_value=1, max_value=2000
    ),
    ParameterSpec(
        name='fc_hz', default=64.0, description='FIR cut-off frequency (Hz).', min_value=0.0
    ),
    ParameterSpec(
        name='epsilon',
        default=DEFAULT_EPSILON,
        description='Tolerance of Eqs. 12-14.',
        min_value=0.0,
        max_value=1.0,
    ),
    ParameterSpec(
        name='n_freq',
        default=1024,
        description='FIR design frequency points N.',
        min_value=16,
        max_value=16384,
    ),
    ParameterSpec(
        name='stopband_bound',
        default=0.0,
        description='Bound on |T_com| above fc (0: none).',
        min_value=0.0,
    ),
    ParameterSpec(name='alpha', default=5.0, description='model_ff alpha.', min_value=1.0),
    ParameterSpec(
        name='plant_model',
        default='model1',
        description='model_ff plant (Table 3).',
        choices=('model1', 'model2'),
    ),
    ParameterSpec(
        name='discretisation',
        default='tustin',
        description='model_ff discretisation.',
        choices=DISCRETISATIONS,
    ),
)
SPEC_FIELDS = tuple(name for name in CompensatorSpec.__dataclass_fields__)


def spec_from_parameters(given: Mapping[str, Any]) -> tuple[CompensatorSpec, float]:
    """The compensator specification and loop rate the parameter values describe."""
    values = resolve(PARAMETERS, given)
    rate = float(values['loop_rate_hz'])
    if not 0 < float(values['fc_hz']) < rate / 2:  # a cross-parameter check
        msg = f'fc_hz: must be above 0 and below Nyquist ({rate / 2:g} Hz), got {values["fc_hz"]:g}'
        raise ParameterError(msg)
    spec = CompensatorSpec(**{name: values[name] for name in SPEC_FIELDS})
    return spec, rate


def design_from_parameters(
    given: Mapping[str, Any], *, base_dir: Path | None = None
) -> CompensatorDesign:
    """Build the design the parameter values describe.

    Raises:
        ParameterError: A refused value.
        CompensatorError: A design that cannot be made.

    """
    spec, rate_hz = spec_from_parameters(given)
    return build_design(spec, rate_hz=rate_hz, base_dir=base_dir)
