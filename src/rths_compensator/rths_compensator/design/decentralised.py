"""Decentralised design files: one SISO design per actuator of a multi-axial test.

A decentralised compensator runs a SISO design on each actuator's target (and, for a feedback
or adaptive design, on its measured stroke; the coupling between the actuators is left to
act). Its design file lists each channel's design, relative to itself: a design file
(:func:`~rths_compensator.design.compensator_design.write_design`'s form: a feedforward or a
feedback filter), or, for a design that adapts while it runs (an adaptive law), which a design
file cannot carry, its type and parameters, built again when the file is read (a value that
names a file as its absolute path)::

    type: decentralised
    rate_hz: 1024.0
    channels: 2
    designs:
    - decentralised_channel_1.yaml
    - {type: ats, parameters: {...}}
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from rths_compensator.design.compensator_design import (
    CompensatorDesign,
    CompensatorError,
    read_design,
    write_design,
)
from rths_compensator.design.mimo_fir import read_channel_design_file

__all__ = [
    'DECENTRALISED_TYPE',
    'check_decentralised',
    'read_decentralised_design',
    'write_decentralised_design',
]

DECENTRALISED_TYPE = 'decentralised'
"""The ``type`` of a decentralised design file."""


DesignBuilder = Callable[[str, Mapping[str, Any], Path], CompensatorDesign]
"""Builds a channel's design from its type, its parameters and the folder paths are relative
to (the registry's ``build_design``, which this record does not import)."""


def write_decentralised_design(path: Path, designs: Sequence[CompensatorDesign]) -> None:
    """Write ``path`` and each channel's design file beside it (``<stem>_channel_<i>.yaml``).

    A design that adapts while it runs is written as its type and parameters (a value that
    names an existing file as its absolute path), to be built again when the file is read.

    Raises:
        CompensatorError: A design decentralised channels cannot run (:func:`check_decentralised`).

    """
    check_decentralised(designs)
    path.parent.mkdir(parents=True, exist_ok=True)
    entries: list[str | dict[str, Any]] = []
    for i, design in enumerate(designs, start=1):
        if design.adaptation is not None:
            parameters = {k: _absolute_if_file(v) for k, v in design.parameters.items()}
            entries.append({'type': design.type, 'parameters': parameters})
            continue
        channel = path.with_name(f'{path.stem}_channel_{i}.yaml')
        write_design(channel, design)
        entries.append(channel.name)
    doc = {
        'type': DECENTRALISED_TYPE,
        'rate_hz': float(designs[0].rate_hz),
        'channels': len(designs),
        'designs': entries,
    }
    path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding='utf-8')


def _absolute_if_file(value: Any) -> Any:
    """A relative path of an existing file as an absolute one; any other value as it is."""
    if isinstance(value, str) and value and not Path(value).is_absolute() and Path(value).is_file():
        return str(Path(value).resolve())
    return value


def check_decentralised(designs: Sequence[CompensatorDesign]) -> None:
    """Refuse what a decentralised channel cannot run: the adaptive FIR's re-identification.

    Raises:
        CompensatorError: A design that re-identifies its plant while it runs (its channel).

    """
    for i, design in enumerate(designs, start=1):
        if design.retuning is not None:
            msg = (
                f'channel {i}: {design.type} re-identifies its plant while it runs, which one '
                "actuator's compensator node does and a decentralised channel does not; give "
                'it without adapt_interval_s'
            )
            raise CompensatorError(msg)


def read_decentralised_design(
    path: Path,
    *,
    rate_hz: float,
    channels: int,
    known_types: Collection[str] | None = None,
    doc: Mapping[str, Any] | None = None,
    build: DesignBuilder | None = None,
) -> tuple[CompensatorDesign, ...]:
    """Read and check a decentralised design file and its channels' designs.

    ``doc``: the file's content, where the caller has read it already. ``build`` makes the
    channels given by type and parameters (their relative paths from the file's folder).

    Raises:
        CompensatorError: Missing file, a field (named) that is missing or wrong, another
            number of actuators, or a channel's design refused (named, with the channel).

    """
    doc = read_channel_design_file(
        path,
        kind=DECENTRALISED_TYPE,
        fields='rate_hz, channels, designs',
        error=CompensatorError,
        doc=doc,
    )
    entries = doc.get('designs')
    if not isinstance(entries, list) or not all(_is_entry(e) for e in entries):
        msg = (
            f'{path}: designs: expected a list of design file names or of {{type, parameters}}, '
            f'got {entries!r}'
        )
        raise CompensatorError(msg)
    if len(entries) != channels or doc.get('channels', len(entries)) != len(entries):
        msg = f'{path}: designs: {len(entries)} channels, the test has {channels} actuators'
        raise CompensatorError(msg)
    designs = []
    for i, entry in enumerate(entries, start=1):
        try:
            if isinstance(entry, str):
                design = read_design(path.parent / entry, rate_hz=rate_hz, known_types=known_types)
            elif build is None:
                msg = f'type {entry["type"]} is built when read, and nothing here builds it'
                raise CompensatorError(msg)
            else:
                design = build(str(entry['type']), entry.get('parameters') or {}, path.parent)
        except (CompensatorError, ValueError) as err:
            msg = f'{path}: designs: channel {i}: {err}'
            raise CompensatorError(msg) from None
        designs.append(design)
    try:
        check_decentralised(designs)
    except CompensatorError as err:
        msg = f'{path}: designs: {err}'
        raise CompensatorError(msg) from None
    return tuple(designs)


def _is_entry(entry: object) -> bool:
    """A design file's name, or a mapping with a ``type`` (and ``parameters``, a mapping)."""
    if isinstance(entry, str):
        return bool(entry)
    return (
        isinstance(entry, dict)
        and isinstance(entry.get('type'), str)
        and isinstance(entry.get('parameters', {}), dict)
    )
