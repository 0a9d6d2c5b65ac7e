"""The code base stays ruff-clean (lint and format, 100 columns; settings in pyproject.toml)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from helpers import ROOT

RUFF = Path(sys.executable).parent / 'ruff'


def test_ruff_check_and_format():
    for args in (['check', 'src', 'tests'], ['format', '--check', 'src', 'tests']):
        proc = subprocess.run(
            [str(RUFF), *args], cwd=ROOT, capture_output=True, text=True, check=False
        )
        assert proc.returncode == 0, proc.stdout + proc.stderr
