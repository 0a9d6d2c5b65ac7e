"""What every ``rths`` verb shares: its parser class, the one-line refusal, JSON output."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, NoReturn

from rths_msgs_py.errors import ExitCode
from rths_msgs_py.files import finite_json


class Parser(argparse.ArgumentParser):
    """An argument parser whose usage error is one line and exit code 2."""

    def error(self, message: str) -> NoReturn:
        """Print ``prog: error: message`` and exit with :attr:`ExitCode.REFUSED`."""
        self.exit(ExitCode.REFUSED, f'{self.prog}: error: {message}\n')


def fail(message: str, code: int = ExitCode.REFUSED) -> int:
    """Print ``error: message`` to stderr and return ``code`` (a verb's exit code)."""
    print(f'error: {message}', file=sys.stderr)
    return code


def write_json(path: Path, data: dict[str, Any]) -> None:
    """Write ``data`` as valid JSON (no ``Infinity`` or ``NaN``), creating the folder."""
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(finite_json(data), indent=2, allow_nan=False)
    path.write_text(text + '\n', encoding='utf-8')
