"""Reading the project's YAML files and resolving their paths, with errors that name the file.

The typed fields of a file's mappings are read with :func:`number_field`,
:func:`flag_field` and :func:`mapping_field`, whose errors name the field as
``where.key`` (the caller adds the file).

Every YAML file rths reads is read by :func:`load_yaml`, whose scalars follow rclpy's
parameter-file parser (``rcl_yaml_param_parser``) where YAML 1.1 differs: a plain scalar in
exponent form without a dot or a sign in the exponent (``1e6``, ``5e-3``, ``1.403e6``) is a
double there, and a string to PyYAML's YAML 1.1 resolver. One parser, the same answer as the
nodes.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

_EXPONENT_FLOAT = re.compile(r'^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$')
"""Floats in exponent form that YAML 1.1 leaves as strings (its own need ``1.0e+6``)."""


class ParameterLoader(yaml.SafeLoader):
    """PyYAML's safe loader with the doubles of rclpy's parameter files (module docstring)."""


ParameterLoader.add_implicit_resolver(
    'tag:yaml.org,2002:float', _EXPONENT_FLOAT, list('-+0123456789.')
)


def load_yaml(text: str) -> Any:
    """Parse YAML text as a ROS 2 parameters file is parsed (module docstring).

    Raises:
        yaml.YAMLError: Not valid YAML.

    """
    return yaml.load(text, Loader=ParameterLoader)  # noqa: S506 - a SafeLoader subclass


def read_text_file(path: Path, *, error: type[ValueError]) -> str:
    """The UTF-8 text of ``path``; ``error`` naming the file if it cannot be read as text.

    A binary file (a bag, a ``.mat`` file given where a YAML file belongs), a folder or an
    unreadable file is refused in one line, not with the decoder's traceback.
    """
    try:
        return path.read_text(encoding='utf-8')
    except UnicodeDecodeError as err:
        msg = (
            f'{path}: not a text file (byte 0x{err.object[err.start]:02x} at offset '
            f'{err.start} is not UTF-8); expected a YAML file'
        )
        raise error(msg) from None
    except OSError as err:
        msg = f'{path}: cannot be read ({err.strerror or err})'
        raise error(msg) from None


def load_yaml_file(path: Path, *, error: type[ValueError]) -> Any:
    """:func:`load_yaml` of a file; ``error`` naming the file for unreadable text or YAML."""
    try:
        return load_yaml(read_text_file(path, error=error))
    except yaml.YAMLError as err:
        msg = f'{path}: not valid YAML ({err})'.replace('\n', ' ')
        raise error(msg) from None


def read_mapping(
    path: Path, *, error: type[ValueError], missing: str, shape: str
) -> dict[str, Any]:
    """Read a YAML file whose top level is a mapping.

    Args:
        path: The file.
        error: The exception class to raise (the caller's own error type).
        missing: Message when the file does not exist (``{path}`` is filled in).
        shape: What the top level should be, for the message when it is not a mapping.

    Raises:
        error: Missing file, invalid YAML, or a top level that is not a mapping.

    """
    if not path.is_file():
        raise error(missing.format(path=path))
    doc = load_yaml_file(path, error=error)
    if not isinstance(doc, dict):
        msg = f'{path}: expected {shape}'
        raise error(msg)
    return doc


def _field(key: str, where: str, file: Path | str | None) -> str:
    """A field's name in a message: ``FILE: where.key`` (each part when given)."""
    name = f'{where}.{key}' if where else key
    return f'{file}: {name}' if file is not None else name


def _given(tree: Mapping[str, Any], key: str) -> str:
    return repr(tree[key]) if key in tree else 'nothing (missing)'


def number_field(
    tree: Mapping[str, Any],
    key: str,
    *,
    error: type[ValueError],
    where: str = '',
    file: Path | str | None = None,
    minimum: float | None = None,
    above: bool = False,
    default: float | None = None,
) -> float:
    """``tree[key]`` as a finite number (not a bool), at least ``minimum`` (above it, if asked).

    ``default`` is the value when the key is absent (``None``: the key is required).

    Raises:
        error: ``FILE: where.key: must be a finite number`` or ``must be > (>=) minimum``.

    """
    if key not in tree and default is not None:
        return default
    value = tree.get(key)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        msg = f'{_field(key, where, file)}: must be a finite number, got {_given(tree, key)}'
        raise error(msg)
    if minimum is not None and (value <= minimum if above else value < minimum):
        bound = f'{">" if above else ">="} {minimum:g}'
        msg = f'{_field(key, where, file)}: must be {bound}, got {value!r}'
        raise error(msg)
    return float(value)


def whole_number_field(
    tree: Mapping[str, Any],
    key: str,
    *,
    error: type[ValueError],
    where: str = '',
    file: Path | str | None = None,
    minimum: int = 0,
    default: int | None = None,
) -> int:
    """``tree[key]`` as a whole number (not a bool, not a float) of at least ``minimum``.

    ``default`` is the value when the key is absent (``None``: the key is required).

    Raises:
        error: ``FILE: where.key: must be a whole number >= minimum``.

    """
    if key not in tree and default is not None:
        return default
    value = tree.get(key)
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        msg = (
            f'{_field(key, where, file)}: must be a whole number >= {minimum}, '
            f'got {_given(tree, key)}'
        )
        raise error(msg)
    return value


def flag_field(
    tree: Mapping[str, Any],
    key: str,
    *,
    error: type[ValueError],
    default: bool,
    where: str = '',
    file: Path | str | None = None,
) -> bool:
    """``tree[key]`` as ``true`` or ``false`` (``default`` when absent).

    Raises:
        error: ``FILE: where.key: expected true or false``.

    """
    value = tree.get(key, default)
    if not isinstance(value, bool):
        msg = f'{_field(key, where, file)}: expected true or false, got {value!r}'
        raise error(msg)
    return value


def mapping_field(
    tree: Mapping[str, Any],
    key: str,
    *,
    error: type[ValueError],
    where: str = '',
    file: Path | str | None = None,
    empty: bool = False,
) -> Mapping[str, Any]:
    """``tree[key]`` as a mapping (one that is not empty, unless ``empty``).

    Raises:
        error: ``FILE: where.key: expected a mapping``.

    """
    value = tree.get(key)
    if not isinstance(value, Mapping) or (not value and not empty):
        msg = f'{_field(key, where, file)}: expected a mapping'
        raise error(msg)
    return value


def resolve_path(raw: str, base_dir: Path | None) -> Path:
    """``raw`` as a path; a relative one is taken from ``base_dir`` (when given)."""
    path = Path(raw)
    return path if path.is_absolute() or base_dir is None else base_dir / path


LARGEST_VALUE = 1e150
"""The largest magnitude a number read from a file may have: a larger one's square (an RMS, a
power spectrum) overflows a double, so it is refused where it is read, with its place."""


def too_large(value: float) -> bool:
    """Whether ``value`` is infinite or beyond :data:`LARGEST_VALUE` in magnitude (not nan)."""
    return abs(value) > LARGEST_VALUE


def finite_json(value: Any) -> Any:
    """``value`` with every non-finite float replaced by ``None``: what ``json`` can write.

    JSON has no ``NaN`` or ``Infinity``; a figure that could not be computed is ``null``.
    """
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite_json(v) for v in value]
    return value
