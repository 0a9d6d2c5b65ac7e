"""The compensator node's parameters and how they build the core (no rclpy)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from rths_compensator.compensators import (
    COMPENSATOR_TYPES,
    CompensatorDesign,
    CompensatorSpec,
    build_design,
)
from rths_msgs_py.params import EXPECTED_RECORDERS, LOOP_RATE, ParameterSpec, resolve

PARAMETERS: tuple[ParameterSpec, ...] = (
    LOOP_RATE,
    EXPECTED_RECORDERS,
    ParameterSpec(
        name='type',
        default='none',
        description='Active compensator type.',
        choices=COMPENSATOR_TYPES,
    ),
)


def spec_from_parameters(given: Mapping[str, Any]) -> tuple[CompensatorSpec, float]:
    """The compensator specification and loop rate the parameter values describe."""
    values = resolve(PARAMETERS, given)
    return CompensatorSpec(type=str(values['type'])), float(values['loop_rate_hz'])


def design_from_parameters(given: Mapping[str, Any]) -> CompensatorDesign:
    """Build the design the parameter values describe.

    Raises:
        ParameterError: A refused value.
        CompensatorError: A design that cannot be made.

    """
    spec, rate_hz = spec_from_parameters(given)
    return build_design(spec, rate_hz=rate_hz)
