"""Node parameters as data: one declaration serves the node, the launcher and the docs.

Each package lists its node's parameters as :class:`ParameterSpec` entries. The node declares
them with descriptors (:func:`rths_msgs_py.runtime.ros.declare_parameters`); ``rths run`` checks a
parameters file against the same list before it starts any process, so a bad file is refused
with the field's name and nothing is lost.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any, cast

from rths_msgs_py.errors import RthsError
from rths_msgs_py.sampling import DEFAULT_SAMPLING, SAMPLINGS

ParameterValue = bool | int | float | str


class ParameterError(RthsError, ValueError):
    """A parameter value is refused; the message starts with the parameter's name."""


@dataclass(frozen=True, kw_only=True)
class ParameterSpec:
    """One declared parameter.

    Attributes:
        name: Parameter name (dots group related ones, e.g. ``signal.peak_m``).
        default: Default value; its Python type is the parameter's type.
        description: One line for ``ros2 param describe``.
        read_only: Structural parameters that cannot change after start.
        min_value: Inclusive lower bound for numbers.
        max_value: Inclusive upper bound for numbers.
        choices: Allowed values for strings.
        choices_from: Gives the allowed values when they are asked for, for choices that a
            registry holds (the registered plants); used instead of ``choices``.
        flag: The command-line option of the parameter where one takes it (``n`` for
            ``--n``); by default the name with ``-`` for ``_``.
        path: A file path: a relative one is taken from the experiment file's folder.

    """

    name: str
    default: ParameterValue
    description: str
    read_only: bool = False
    min_value: float | None = None
    max_value: float | None = None
    choices: tuple[str, ...] = ()
    choices_from: Callable[[], tuple[str, ...]] | None = None
    flag: str = ''
    path: bool = False

    @property
    def allowed_choices(self) -> tuple[str, ...]:
        """The allowed values of a string parameter (empty: any)."""
        return self.choices_from() if self.choices_from is not None else self.choices

    @property
    def option(self) -> str:
        """The command-line option, ``--`` and the flag."""
        return '--' + (self.flag or self.name.replace('_', '-').replace('.', '-'))

    def check(self, value: Any) -> ParameterValue:
        """Return ``value`` converted to this parameter's type, or raise ParameterError."""
        kind = type(self.default)
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if type(value) is not kind:
            msg = f'{self.name}: expected {kind.__name__}, got {value!r}'
            raise ParameterError(msg)
        if kind is float and isinstance(value, float) and not math.isfinite(value):
            msg = f'{self.name}: must be finite, got {value!r}'
            raise ParameterError(msg)
        # only a number has bounds (given to a string, they raise the comparison's TypeError)
        number = cast('float', value)
        if self.min_value is not None and number < self.min_value:
            msg = f'{self.name}: must be >= {self.min_value:g}, got {value!r}'
            raise ParameterError(msg)
        if self.max_value is not None and number > self.max_value:
            msg = f'{self.name}: must be <= {self.max_value:g}, got {value!r}'
            raise ParameterError(msg)
        allowed = self.allowed_choices
        if allowed and value not in allowed:
            msg = f'{self.name}: must be one of {", ".join(allowed)}, got {value!r}'
            raise ParameterError(msg)
        return value


LOOP_RATE = ParameterSpec(
    name='loop_rate_hz',
    default=1024.0,
    description='Loop rate in Hz; every node of a test must use the same.',
    read_only=True,
    min_value=1.0,
    max_value=65536.0,
)

SAMPLING = ParameterSpec(
    name='sampling',
    default=DEFAULT_SAMPLING,
    description=(
        'When the measurement of step k is taken: tick (when command k is sent, as a lab '
        'records; the paper) or end_of_hold (when command k has been held one period).'
    ),
    read_only=True,
    choices=SAMPLINGS,
)


def resolve(specs: Iterable[ParameterSpec], given: Mapping[str, Any]) -> dict[str, ParameterValue]:
    """Check ``given`` against ``specs`` and fill in defaults.

    Raises:
        ParameterError: An unknown name or a refused value.

    """
    table = {spec.name: spec for spec in specs}
    unknown = sorted(set(given) - set(table))
    if unknown:
        msg = f'{unknown[0]}: unknown parameter (known: {", ".join(sorted(table))})'
        raise ParameterError(msg)
    return {name: spec.check(given.get(name, spec.default)) for name, spec in table.items()}


EXPECTED_RECORDERS = ParameterSpec(
    name='expected_recorders',
    default=0,
    description='Recorders each loop publisher must have matched before the node is ready.',
    read_only=True,
    min_value=0,
)
