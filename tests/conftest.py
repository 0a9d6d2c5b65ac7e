"""Shared fixtures: the repository's paths and an isolated ROS 2 environment per test."""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'
RTHS = Path(sys.executable).parent / 'rths'
_domains = itertools.count()


@pytest.fixture
def ros_env() -> dict[str, str]:
    """Environment with a domain id of this test's own and localhost-only discovery."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(20 + (os.getpid() + next(_domains)) % 70)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    return env


def run_rths(
    *args: str | Path, env: dict[str, str] | None = None, timeout: float = 300
) -> subprocess.CompletedProcess[str]:
    """Run the installed ``rths`` tool and capture its output."""
    return subprocess.run(
        [str(RTHS), *map(str, args)],
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def write_experiment(path: Path, *, duration_s: float = 6.0, **sections: dict) -> Path:
    """An experiment file based on the standard tracking test, with overrides per node."""
    import yaml

    doc = yaml.safe_load((CONFIG / 'tracking_blwn.yaml').read_text())
    doc['substructure']['ros__parameters']['signal']['duration_s'] = duration_s
    for node, params in sections.items():
        target = doc.setdefault(node, {'ros__parameters': {}})['ros__parameters']
        for key, value in params.items():
            *parents, leaf = key.split('.')
            for part in parents:
                target = target.setdefault(part, {})
            target[leaf] = value
            target = doc[node]['ros__parameters']
    path.write_text(yaml.safe_dump(doc))
    return path
