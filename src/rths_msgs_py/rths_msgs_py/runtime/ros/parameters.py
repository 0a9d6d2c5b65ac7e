"""Node parameters declared from their specs: descriptors (range, choices) and checked values."""

from __future__ import annotations

import sys
from collections.abc import Iterable
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException

from rths_msgs_py.params import ParameterError, ParameterSpec, ParameterValue


def descriptor_of(spec: ParameterSpec) -> ParameterDescriptor:
    """The ``ParameterDescriptor`` for ``spec``: description, range, choices, read-only."""
    descriptor = ParameterDescriptor(
        name=spec.name,
        description=spec.description,
        read_only=spec.read_only,
        additional_constraints=(
            f'one of: {", ".join(spec.allowed_choices)}' if spec.allowed_choices else ''
        ),
    )
    bounded = spec.min_value is not None or spec.max_value is not None
    if bounded and isinstance(spec.default, float):
        low = -sys.float_info.max if spec.min_value is None else spec.min_value
        high = sys.float_info.max if spec.max_value is None else spec.max_value
        descriptor.floating_point_range = [
            FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)
        ]
    elif bounded and not isinstance(spec.default, (bool, str)):
        low = -(2**63) if spec.min_value is None else int(spec.min_value)
        high = 2**63 - 1 if spec.max_value is None else int(spec.max_value)
        descriptor.integer_range = [IntegerRange(from_value=low, to_value=high, step=0)]
    return descriptor


def declare_parameters(node: Any, specs: Iterable[ParameterSpec]) -> dict[str, ParameterValue]:
    """Declare ``specs`` on ``node`` with their descriptors and return the checked values.

    Raises:
        ParameterError: A value from a parameters file or ``-p`` is refused.

    """
    values: dict[str, ParameterValue] = {}
    for spec in specs:
        try:
            param = node.declare_parameter(spec.name, spec.default, descriptor_of(spec))
        except InvalidParameterTypeException:
            msg = f'{spec.name}: expected {type(spec.default).__name__} (e.g. {spec.default!r})'
            raise ParameterError(msg) from None
        values[spec.name] = spec.check(param.value)
    return values
