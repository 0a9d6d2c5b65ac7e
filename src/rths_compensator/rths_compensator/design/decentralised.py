"""Decentralised design files: one SISO design per actuator of a multi-axial test.

A decentralised compensator runs a SISO design on each actuator's target alone (the coupling
between the actuators is left to act). Its design file names each channel's design file
(:func:`~rths_compensator.design.compensator_design.write_design`'s form), relative to itself::

    type: decentralised
    rate_hz: 1024.0
    channels: 2
    designs: [decentralised_channel_1.yaml, decentralised_channel_2.yaml]

The node runs them feedforward: a design that uses the measured stroke is refused.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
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

__all__ = ['DECENTRALISED_TYPE', 'read_decentralised_design', 'write_decentralised_design']

DECENTRALISED_TYPE = 'decentralised'
"""The ``type`` of a decentralised design file."""


def write_decentralised_design(path: Path, designs: Sequence[CompensatorDesign]) -> None:
    """Write ``path`` and each channel's design file beside it (``<stem>_channel_<i>.yaml``).

    Raises:
        CompensatorError: A design that uses the measured stroke (a feedback filter or an
            adaptive law, which a design file does not carry and the node does not run).

    """
    for i, design in enumerate(designs, start=1):
        if design.needs_measurement:
            raise CompensatorError(_feedback_refused(path, i, design.type))
    path.parent.mkdir(parents=True, exist_ok=True)
    names = []
    for i, design in enumerate(designs, start=1):
        channel = path.with_name(f'{path.stem}_channel_{i}.yaml')
        write_design(channel, design)
        names.append(channel.name)
    doc = {
        'type': DECENTRALISED_TYPE,
        'rate_hz': float(designs[0].rate_hz),
        'channels': len(designs),
        'designs': names,
    }
    path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding='utf-8')


def read_decentralised_design(
    path: Path,
    *,
    rate_hz: float,
    channels: int,
    known_types: Collection[str] | None = None,
    doc: Mapping[str, Any] | None = None,
) -> tuple[CompensatorDesign, ...]:
    """Read and check a decentralised design file and its channels' design files.

    ``doc``: the file's content, where the caller has read it already.

    Raises:
        CompensatorError: Missing file, a field (named) that is missing or wrong, another
            number of actuators, a channel's design file refused (named, with the channel), or
            a design that uses the measured stroke.

    """
    doc = read_channel_design_file(
        path,
        kind=DECENTRALISED_TYPE,
        fields='rate_hz, channels, designs',
        error=CompensatorError,
        doc=doc,
    )
    names = doc.get('designs')
    if not isinstance(names, list) or not all(isinstance(n, str) and n for n in names):
        msg = f'{path}: designs: expected a list of design file names, got {names!r}'
        raise CompensatorError(msg)
    if len(names) != channels or doc.get('channels', len(names)) != len(names):
        msg = f'{path}: designs: {len(names)} channels, the test has {channels} actuators'
        raise CompensatorError(msg)
    designs = []
    for i, name in enumerate(names, start=1):
        try:
            design = read_design(path.parent / name, rate_hz=rate_hz, known_types=known_types)
        except CompensatorError as err:
            msg = f'{path}: designs: channel {i}: {err}'
            raise CompensatorError(msg) from None
        if design.needs_measurement:
            raise CompensatorError(_feedback_refused(path, i, design.type))
        designs.append(design)
    return tuple(designs)


def _feedback_refused(path: Path, channel: int, kind: str) -> str:
    return (
        f'{path}: designs: channel {channel}: type {kind} uses the measured stroke; a '
        "multi-axial test's compensator node runs feedforward designs per actuator"
    )
