"""Plant files: a plant in YAML by its ``type`` (``tf``, ``zpk``, ``ss``, ``arx``, or registered).

:func:`load_plant_file` reads a top-level ``plant:`` mapping and discretises it exactly at the
loop rate (:func:`~rths_msgs_py.models.plants.discretise`), its delay included; an ``arx``
file (what ``rths identify`` writes) is a discrete model at its own rate. A type is a
:class:`PlantFileKind` (:func:`register_plant_file_kind` adds one).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rths_msgs_py.files import number_field, read_mapping, whole_number_field
from rths_msgs_py.models.arx import ArxModel, ModelError
from rths_msgs_py.models.plants import (
    ContinuousPlant,
    DiscretePlant,
    PlantError,
    arx_to_discrete,
    discretise,
    finite_vector,
)
from rths_msgs_py.registry import Registry

PlantFileParser = Callable[[Mapping[str, Any], str, int], 'ContinuousPlant | ArxModel']
"""``(plant mapping, name, delay_steps) -> model``: one plant-file kind's reader."""


@dataclass(frozen=True, kw_only=True)
class PlantFileKind:
    """A ``type`` of plant file: which fields it reads and how it makes the model.

    Attributes:
        name: The ``plant.type`` value (``tf``).
        summary: The fields it reads, for help texts and docs.
        parse: Reads the mapping into a continuous plant (discretised exactly at the loop
            rate, the file's delay included) or a discrete ARX model (at its own rate).

    """

    name: str
    summary: str
    parse: PlantFileParser


_FILE_KINDS: Registry[PlantFileKind] = Registry(
    what='plant-file type', field='plant.type', name_of=lambda kind: kind.name, error=PlantError
)


def register_plant_file_kind(kind: PlantFileKind) -> PlantFileKind:
    """Add a ``plant.type`` that plant files may use; returns it.

    Raises:
        PlantError: The type is taken.

    """
    return _FILE_KINDS.register(kind)


def unregister_plant_file_kind(name: str) -> PlantFileKind:
    """Remove a plant-file type (tests and interactive sessions); returns it.

    Raises:
        PlantError: No such type.

    """
    return _FILE_KINDS.unregister(name)


def plant_file_kinds() -> tuple[PlantFileKind, ...]:
    """The registered plant-file types, in registration order."""
    return _FILE_KINDS.items()


def _complex_list(name: str, values: Any) -> list[complex]:
    if not isinstance(values, list):
        msg = f'{name}: expected a list'
        raise PlantError(msg)
    out = []
    for v in values:
        try:
            out.append(
                complex(v[0], v[1]) if isinstance(v, list) else complex(str(v).replace(' ', ''))
            )
        except (TypeError, ValueError, IndexError):
            msg = f'{name}: {v!r} is not a number (use -3, "-1+2j" or [re, im])'
            raise PlantError(msg) from None
    return out


def plant_from_mapping(
    doc: Mapping[str, Any], *, rate_hz: float, source: str = 'plant'
) -> DiscretePlant:
    """Build a plant from a parsed ``plant:`` mapping (see :func:`load_plant_file`).

    Raises:
        PlantError: The first problem, naming the field.

    """
    kind = doc.get('type')
    name = str(doc.get('name', source))
    if 'delay_s' in doc and 'delay_steps' in doc:
        msg = 'plant: give delay_s or delay_steps, not both'
        raise PlantError(msg)
    delay_s = number_field(doc, 'delay_s', where='plant', error=PlantError, default=0.0)
    delay_steps = whole_number_field(doc, 'delay_steps', where='plant', error=PlantError, default=0)
    delay_total_s = delay_s + delay_steps / rate_hz
    parse = _FILE_KINDS.get(str(kind)).parse
    try:
        model = parse(doc, name, delay_steps)
    except ModelError as err:
        raise PlantError(str(err)) from None
    if isinstance(model, ArxModel):  # discrete, at its own rate; its delay_steps is in it
        return arx_to_discrete(model, rate_hz=rate_hz, delay_s=delay_s)
    return discretise(model, rate_hz=rate_hz, delay_s=delay_total_s)


def _read_tf(doc: Mapping[str, Any], name: str, _delay_steps: int) -> ContinuousPlant:
    return ContinuousPlant(
        name=name,
        num=tuple(finite_vector('plant.num', doc.get('num'))),
        den=tuple(finite_vector('plant.den', doc.get('den'))),
    )


def _read_zpk(doc: Mapping[str, Any], name: str, _delay_steps: int) -> ContinuousPlant:
    gain = doc.get('gain', 1.0)
    try:
        k = float(gain)
    except (TypeError, ValueError):
        k = math.nan
    if isinstance(gain, bool) or not math.isfinite(k) or k == 0:
        msg = f'plant.gain: expected a finite, non-zero number, got {gain!r}'
        raise PlantError(msg)
    return ContinuousPlant.from_zpk(
        name,
        _complex_list('plant.zeros', doc.get('zeros', [])),
        _complex_list('plant.poles', doc.get('poles')),
        k,
    )


def _read_ss(doc: Mapping[str, Any], name: str, _delay_steps: int) -> ContinuousPlant:
    return ContinuousPlant.from_state_space(
        name, doc.get('A'), doc.get('B'), doc.get('C'), doc.get('D', 0.0)
    )


def _read_arx(doc: Mapping[str, Any], name: str, delay_steps: int) -> ArxModel:
    return ArxModel(
        name=name,
        a=finite_vector('plant.a', doc.get('a')),
        b=finite_vector('plant.b', doc.get('b')),
        rate_hz=float(doc.get('fs', float('nan'))),
        delay_steps=delay_steps,
    )


for _kind in (
    PlantFileKind(
        name='tf', summary='num, den: a continuous transfer function (s)', parse=_read_tf
    ),
    PlantFileKind(
        name='zpk', summary='zeros, poles (rad/s), gain: zeros-poles-gain', parse=_read_zpk
    ),
    PlantFileKind(name='ss', summary='A, B, C, D: continuous state space', parse=_read_ss),
    PlantFileKind(
        name='arx', summary='a, b, fs: a discrete ARX model (Eq. 4; rths identify)', parse=_read_arx
    ),
):
    register_plant_file_kind(_kind)


def load_plant_file(path: Path, *, rate_hz: float) -> DiscretePlant:
    """Read a plant from YAML: a top-level ``plant:`` mapping with a ``type``.

    The types are the registered :class:`PlantFileKind` entries: ``tf`` (``num``, ``den`` in
    s, highest power first), ``zpk`` (``zeros``, ``poles`` in rad/s, ``gain``), ``ss`` (``A``,
    ``B``, ``C``, ``D``), ``arx`` (``a`` with ``a0 = 1``, ``b`` with ``b1`` the direct term,
    ``fs``); each with an optional ``delay_s`` or ``delay_steps``. Model files written by
    ``rths identify`` are ARX plant files.

    Raises:
        PlantError: Missing file, bad YAML or a bad field (named, with the file).

    """
    doc = read_mapping(
        path,
        error=PlantError,
        missing='plant_file: no such file: {path}',
        shape='a top-level "plant:" mapping',
    )
    if not isinstance(doc.get('plant'), Mapping):
        msg = f'{path}: expected a top-level "plant:" mapping'
        raise PlantError(msg)
    try:
        return plant_from_mapping(doc['plant'], rate_hz=rate_hz, source=path.stem)
    except PlantError as err:
        msg = f'{path}: {err}'
        raise PlantError(msg) from None
