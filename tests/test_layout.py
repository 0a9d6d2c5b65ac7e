"""The code's layout: its import contracts, and how the tests reach the code.

* The layers are import-linter contracts (``[tool.importlinter]`` in pyproject.toml, run by
  ``make lint`` too): the packages and the layers inside each, the command-line tool on top,
  ROS 2 only in the node modules, the ROS runtime wrapper only in the nodes. They hold, and an
  import that breaks one fails (a scratch copy with one added).
* Tests reach the CLI through ``helpers.run_rths`` only.
* Tests use public names only: no ``from x import _y``, no ``module._y``, no private name
  handed to ``monkeypatch.setattr`` and the like.
"""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from helpers import ROOT

SRC = ROOT / 'src'
TESTS = ROOT / 'tests'
PACKAGES = ('rths_msgs_py', 'rths_compensator', 'rths_actuator_sim', 'rths_substructure')


def source_modules() -> Iterator[tuple[str, Path]]:
    """Every module of the four packages: its dotted name and its file."""
    for package in PACKAGES:
        base = SRC / package
        for path in sorted((base / package).rglob('*.py')):
            parts = path.relative_to(base).with_suffix('').parts
            if parts[-1] == '__init__':
                parts = parts[:-1]
            yield '.'.join(parts), path


def suite_files() -> list[Path]:
    """Every Python file of the test suite (tests, helpers and conftest)."""
    return sorted(TESTS.glob('*.py'))


def imported_modules(tree: ast.Module, module: str, *, is_package: bool) -> set[str]:
    """Every module an ``import`` or ``from ... import`` names, at any depth of the file.

    ``from a.b import c`` gives ``a.b`` and ``a.b.c`` (``c`` may be a module); relative
    imports are resolved against ``module``.
    """
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:
                parent = module.split('.')
                parent = parent[: len(parent) - node.level + (1 if is_package else 0)]
                base = '.'.join([*parent, base] if base else parent)
            names.add(base)
            names.update(f'{base}.{alias.name}' for alias in node.names)
    return names


def is_cli(module: str) -> bool:
    """A module of the command-line tool (``rths_substructure.cli.*``, ``rths_compensator.cli``)."""
    parts = module.split('.')
    return parts[0] in PACKAGES and 'cli' in parts


def parsed(path: Path) -> ast.Module:
    return ast.parse(path.read_text(encoding='utf-8'), filename=str(path))


MODULES = {
    name: (path, imported_modules(parsed(path), name, is_package=path.name == '__init__.py'))
    for name, path in source_modules()
}


def test_the_walk_finds_every_package():
    assert {name.partition('.')[0] for name in MODULES} == set(PACKAGES)
    assert len(MODULES) > 40
    assert is_cli('rths_substructure.cli.identify')
    assert is_cli('rths_compensator.cli')
    assert not is_cli('rths_substructure.studies.identification')


def lint_imports(cwd: Path, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """``lint-imports`` (import-linter) on the contracts of ``cwd/pyproject.toml``."""
    return subprocess.run(
        [str(Path(sys.executable).parent / 'lint-imports'), '--no-cache'],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


def test_the_import_contracts_hold():
    """The layers of pyproject.toml's [tool.importlinter] (also run by ``make lint``)."""
    result = lint_imports(ROOT)
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'Contracts: 9 kept, 0 broken.' in result.stdout, result.stdout


def test_a_forbidden_import_breaks_the_contracts(tmp_path):
    """A scratch copy of the packages: ROS in a core module, and the actuator simulator
    reaching into the compensator (independent packages); each breaks its contract alone."""
    for package in PACKAGES:
        shutil.copytree(
            SRC / package / package, tmp_path / package, ignore=shutil.ignore_patterns('*.pyc')
        )
    shutil.copy(ROOT / 'pyproject.toml', tmp_path)
    with (tmp_path / 'rths_compensator' / 'metrics.py').open('a') as module:
        module.write('\nimport rclpy  # noqa\n')
    with (tmp_path / 'rths_actuator_sim' / 'physical_plants.py').open('a') as module:
        module.write('\nimport rths_compensator.metrics  # noqa\n')
    env = dict(os.environ, PYTHONPATH=str(tmp_path))
    result = lint_imports(tmp_path, env)
    assert result.returncode == 1, result.stdout + result.stderr
    out = ' '.join(result.stdout.split())
    assert 'Contracts: 7 kept, 2 broken.' in out, out
    assert 'rths_compensator.metrics -> rclpy' in out
    assert 'rths_actuator_sim.physical_plants -> rths_compensator.metrics' in out
    assert 'Only the node modules, the ROS runtime and rths param import ROS 2 BROKEN' in out


CLI_ENTRY = 'rths_substructure.cli.main'
"""The tool's entry point, which ``helpers.run_rths`` calls in process (``main(argv)``)."""


def test_tests_reach_the_cli_only_through_run_rths():
    offenders = {
        path.name: sorted(
            m
            for m in imported_modules(parsed(path), '', is_package=False)
            if is_cli(m) and not (path.name == 'helpers.py' and m.startswith(CLI_ENTRY))
        )
        for path in suite_files()
    }
    assert {name: cli for name, cli in offenders.items() if cli} == {}


def is_private(name: str) -> bool:
    """``_name`` but not ``__dunder__``."""
    return name.startswith('_') and not name.startswith('__')


def private_uses(tree: ast.Module) -> list[str]:
    """Private names a test file takes from elsewhere, each as ``line: what``.

    ``from x import _y``; ``z._y`` where ``z`` is a name an import of an rths module binds
    (a module, or a class or function taken from one); and a private name in a string handed
    to ``setattr``/``delattr``/``getattr``/``patch`` (``monkeypatch.setattr(mod, '_y', ...)``,
    ``mock.patch('a.b._y')``).
    """
    found: list[str] = []
    bound: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            for alias in node.names:
                if is_private(alias.name):
                    found.append(f'{node.lineno}: from {node.module} import {alias.name}')
                if (node.module or '').partition('.')[0] in PACKAGES:
                    bound.add(alias.asname or alias.name)
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.partition('.')[0] in PACKAGES:
                    bound.add(alias.asname or alias.name.partition('.')[0])
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and is_private(node.attr):
            root = node.value
            while isinstance(root, ast.Attribute):
                root = root.value
            if isinstance(root, ast.Name) and root.id in bound:
                found.append(f'{node.lineno}: {ast.unparse(node)}')
        elif isinstance(node, ast.Call):
            func = node.func
            called = func.attr if isinstance(func, ast.Attribute) else getattr(func, 'id', '')
            if called in ('setattr', 'delattr', 'getattr', 'patch', 'object'):
                for arg in node.args:
                    if (
                        isinstance(arg, ast.Constant)
                        and isinstance(arg.value, str)
                        and any(is_private(part) for part in arg.value.split('.'))
                    ):
                        found.append(f'{node.lineno}: {ast.unparse(node)}')
    return found


@pytest.mark.parametrize('path', suite_files(), ids=lambda p: p.name)
def test_tests_use_public_names_only(path):
    assert private_uses(parsed(path)) == []


def test_the_private_name_check_sees_each_kind_of_use():
    source = '\n'.join(
        [
            'import rths_substructure.bench.loop',
            'from rths_compensator.identification import arx_fit',
            'from rths_substructure.bench.loop import _machine_floor, bench_loop',
            'import numpy as np',
            'arx_fit._simulation_mse',
            'rths_substructure.bench.loop._bag_span_s',
            'bench_loop._cache',
            "monkeypatch.setattr(arx_fit, '_model_responses', None)",
            "monkeypatch.setattr('rths_compensator.metrics._window', None)",
            'np._core, arx_fit.__name__, _local()',
        ]
    )
    found = [use.split(':')[0] for use in private_uses(ast.parse(source))]
    assert sorted(map(int, found)) == [3, 5, 6, 7, 8, 9]
