"""The base of every rths error and the exit codes of every rths process.

Each package defines its own error classes (``PlantError``, ``DesignError``, ...), all derived
from :class:`RthsError`, so a caller can catch any refusal of rths with one ``except``. The
exit codes are those of the node processes (which the launcher reads) and of the ``rths`` tool.
"""

from __future__ import annotations

import enum


class RthsError(Exception):
    """Every rths error derives from this class.

    The message names what was refused: the file and the field (``plant.a: ...``,
    ``exp.yaml: structure.mass_kg: ...``), so that one printed line says what to fix. Most
    subclasses also derive from ``ValueError`` (a bad value), so ``except ValueError`` keeps
    catching them.
    """


class ExitCode(enum.IntEnum):
    """Exit code of an rths process: a node, the launcher's children, or the ``rths`` tool."""

    OK = 0
    """The run finished (a node: its test ended; the recorder: the bag is closed), or the
    command did what it was asked."""
    FAILED = 1
    """The command ran but its result is not good: a test that did not finish, an analysis
    that is incomplete, a parameter change the node refused."""
    REFUSED = 2
    """The input was refused before anything ran: a bad option, configuration or file (one line
    names the field)."""
    ABORTED = 3
    """The substructure aborted the test (interlock, watchdog, bad sample)."""
    INTERRUPTED = 130
    """A signal (SIGINT, SIGTERM) ended the process before its run did."""
