"""Reading the project's YAML files and resolving their paths, with errors that name the file."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml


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
    try:
        doc = yaml.safe_load(path.read_text(encoding='utf-8'))
    except yaml.YAMLError as err:
        msg = f'{path}: not valid YAML ({err})'.replace('\n', ' ')
        raise error(msg) from None
    if not isinstance(doc, dict):
        msg = f'{path}: expected {shape}'
        raise error(msg)
    return doc


def resolve_path(raw: str, base_dir: Path | None) -> Path:
    """``raw`` as a path; a relative one is taken from ``base_dir`` (when given)."""
    path = Path(raw)
    return path if path.is_absolute() or base_dir is None else base_dir / path
