"""What a node tells the process that launched it, in a small JSON file it keeps up to date.

The launcher learns a run's progress and the live view's address from these files, never from
the wording of a node's log. A node given a ``status_file`` (:data:`STATUS_FILE`) replaces the
whole file at each change (a new file renamed over the old one), so a reader sees the last
complete status or none; the fields are each node's own (:data:`PROGRESS`, :data:`LIVE_VIEW`).
A node process says in a file of its own why its configuration was refused (:data:`REFUSED`),
and the code its run ended with once its close begins (:data:`CLOSING_WITH`;
:data:`PROCESS_STATUS_ENV`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from rths_msgs_py.params import ParameterSpec

STATUS_FILE = ParameterSpec(
    name='status_file',
    default='',
    description=(
        'JSON file this node keeps its status in, for the process that launched it '
        '(empty: none; rths run sets it).'
    ),
    read_only=True,
)
"""The parameter of the nodes that report a status (the substructure and the recorder)."""

PROGRESS = ('step', 'steps', 'state')
"""The substructure's fields: the step it is at, the steps of the test, and once the run has
ended its state (``finished`` or ``aborted``)."""
LIVE_VIEW = ('live_url', 'live_off')
"""The recorder's fields: the live view's address, or why it is not served."""
REFUSED = 'refused'
"""A node process's field when its configuration is refused at start-up: the reason."""
CLOSING_WITH = 'closing_with'
"""A node process's field once its run's exit code is decided and its close begins: that code.
The close after it (the DDS entities' destruction) can overrun in a library and be ended by a
backstop with another code; the launcher takes the process's result from this field."""
PROCESS_STATUS_ENV = 'RTHS_PROCESS_STATUS'
"""The environment variable that names a node process's own status file (the launcher sets it
for each process it starts): the process writes :data:`REFUSED` and :data:`CLOSING_WITH`
there, since a node refused while it is made has no parameters to read a ``status_file``
from."""


def write_status(path: Path, fields: Mapping[str, Any]) -> None:
    """Replace the status at ``path`` with ``fields`` (JSON values), all at once.

    Raises:
        OSError: The folder cannot be written.

    """
    partial = path.with_name(f'.{path.name}.{os.getpid()}')
    partial.write_text(json.dumps(dict(fields), allow_nan=False), encoding='utf-8')
    os.replace(partial, path)


def add_status(path: Path, fields: Mapping[str, Any]) -> None:
    """Add ``fields`` to the status at ``path`` (its other fields kept), all at once.

    Raises:
        OSError: The folder cannot be written.

    """
    write_status(path, {**read_status(path), **fields})


def read_status(path: Path) -> dict[str, Any]:
    """The last status written at ``path``; empty before the first one."""
    try:
        found = json.loads(path.read_text(encoding='utf-8'))
    except (OSError, ValueError):
        return {}
    return found if isinstance(found, dict) else {}
