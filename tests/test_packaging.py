"""Each package is a valid ament_python package that declares what it imports; colcon builds it."""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from configparser import ConfigParser
from pathlib import Path

import pytest

from helpers import ROOT

PACKAGES = {
    'rths_msgs_py': [],
    'rths_compensator': ['compensator'],
    'rths_actuator_sim': ['actuator_sim'],
    'rths_substructure': ['rths', 'substructure', 'recorder'],
}
ROS_PACKAGES = {'rclpy', 'rcl_interfaces', 'std_msgs', 'sensor_msgs', 'diagnostic_msgs'}
"""Imported ROS packages: exec_depend by their own name, from pip as the distributions below."""
DISTRIBUTIONS = {
    'yaml': 'pyyaml',
    'rclpy': 'ros-jazzy-rclpy',
    'rcl_interfaces': 'ros-jazzy-rclpy',
    'std_msgs': 'ros-jazzy-common-interfaces',
    'sensor_msgs': 'ros-jazzy-common-interfaces',
    'diagnostic_msgs': 'ros-jazzy-common-interfaces',
    'foxglove': 'foxglove-sdk',
}
"""Import name to pip distribution, where the two differ."""
ROSDEP_KEYS = {'yaml': 'python3-yaml', 'foxglove': 'python3-foxglove-sdk-pip'}
PIP_ONLY = {'control', 'cvxpy', 'clarabel', 'mcap', 'openseespy', 'rosbags', 'ruamel.yaml.clib'}
"""Not packaged by the distribution: rosdep's ``python3-<name>-pip`` keys."""
USED_BY_NAME = {'rths_compensator': {'clarabel'}, 'rths_substructure': {'ruamel.yaml.clib'}}
"""Needed at run time but never imported: cvxpy runs the solver ``cp.CLARABEL``; rosbags reads
a bag's metadata with ruamel.yaml's C parser when it is installed."""


def imported(name: str) -> set[str]:
    """Top-level modules that package ``name`` imports (anywhere in it), less its own and stdlib."""
    mods = set()
    for path in (ROOT / 'src' / name / name).rglob('*.py'):
        for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
            if isinstance(node, ast.Import):
                mods |= {alias.name.split('.')[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                mods.add(node.module.split('.')[0])
    return {m for m in mods if m not in sys.stdlib_module_names and m != name} | USED_BY_NAME.get(
        name, set()
    )


def install_requires(name: str) -> set[str]:
    tree = ast.parse((ROOT / 'src' / name / 'setup.py').read_text(encoding='utf-8'))
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == 'install_requires':
            return set(ast.literal_eval(node.value))
    raise AssertionError(f'{name}/setup.py: no install_requires')


def exec_depends(name: str) -> set[str]:
    xml = ET.parse(ROOT / 'src' / name / 'package.xml').getroot()
    return {e.text for e in xml.findall('exec_depend')}


def rosdep_key(module: str) -> str:
    if module in ROS_PACKAGES or module in PACKAGES:
        return module
    if module in ROSDEP_KEYS:
        return ROSDEP_KEYS[module]
    return f'python3-{module}-pip' if module in PIP_ONLY else f'python3-{module}'


@pytest.mark.parametrize('name', sorted(PACKAGES))
def test_package_layout(name):
    root = ROOT / 'src' / name
    xml = ET.parse(root / 'package.xml').getroot()
    assert xml.get('format') == '3'
    assert xml.findtext('name') == name
    assert xml.find('export/build_type').text == 'ament_python'
    depends = {e.text for e in xml.findall('exec_depend')}
    assert 'rclpy' in depends or name == 'rths_msgs_py'
    cfg = ConfigParser()
    cfg.read(root / 'setup.cfg')
    assert cfg['install']['install_scripts'] == f'$base/lib/{name}'
    assert (root / 'resource' / name).is_file()
    assert (root / name / 'py.typed').is_file()
    assert (root / 'setup.py').is_file()


@pytest.mark.parametrize('name', sorted(PACKAGES))
def test_setup_py_and_package_xml_declare_exactly_what_the_package_imports(name):
    modules = imported(name)
    assert install_requires(name) == {DISTRIBUTIONS.get(m, m) for m in modules}
    assert exec_depends(name) == {rosdep_key(m) for m in modules}


def test_the_compensator_needs_no_simulator():
    assert 'rths_actuator_sim' not in imported('rths_compensator')
    assert 'rths_actuator_sim' not in install_requires('rths_compensator')
    assert 'rths_actuator_sim' not in exec_depends('rths_compensator')


def test_requirements_txt_lists_every_package_dependency():
    """The run-time part of requirements.txt (above the tools) is the packages' dependencies."""
    text = (ROOT / 'requirements.txt').read_text(encoding='utf-8').split('# build and test tools')
    listed = {
        line.split('[')[0].strip().lower()
        for line in text[0].splitlines()
        if line.strip() and not line.startswith('#')
    }
    needed = {d.lower() for name in PACKAGES for d in install_requires(name)} - set(PACKAGES)
    assert listed == needed


@pytest.mark.slow
def test_colcon_builds_every_package_with_node_executables_where_ros2_run_looks(tmp_path):
    colcon = Path(sys.executable).parent / 'colcon'
    work = tmp_path / 'ws'
    shutil.copytree(
        ROOT / 'src', work / 'src', ignore=shutil.ignore_patterns('*.egg-info', '__pycache__')
    )
    env = dict(os.environ, COLCON_HOME=str(tmp_path / 'colcon_home'))
    proc = subprocess.run(
        [
            str(colcon),
            'build',
            '--base-paths',
            'src',
            '--build-base',
            'build',
            '--install-base',
            'install',
            '--event-handlers',
            'console_direct-',
        ],
        cwd=work,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    for name, executables in PACKAGES.items():
        prefix = work / 'install' / name
        assert (prefix / 'share' / name / 'package.xml').is_file()
        assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / name).is_file()
        for exe in executables:
            path = prefix / 'lib' / name / exe
            assert path.is_file(), f'{path} missing'
            assert os.access(path, os.X_OK)


def test_the_packages_share_one_version_the_changelogs_latest_release():
    """package.xml holds each package's version (setup.py reads it there); all four agree,
    the installed distributions report it, and it is the CHANGELOG's latest release."""
    import re
    from importlib.metadata import version

    versions = {
        name: ET.parse(ROOT / 'src' / name / 'package.xml').findtext('version') for name in PACKAGES
    }
    assert len(set(versions.values())) == 1, versions
    (shared,) = set(versions.values())
    assert {name: version(name) for name in PACKAGES} == versions
    for name in PACKAGES:
        assert "version='" not in (ROOT / 'src' / name / 'setup.py').read_text()
    released = re.findall(r'^## \[(\d+\.\d+\.\d+)\]', (ROOT / 'CHANGELOG.md').read_text(), re.M)
    assert released[0] == shared, (released[:2], shared)


def test_rosbags_reads_a_bags_metadata_with_ruamels_c_parser():
    """rosbags opens every bag through ``YAML(typ='safe')``: with ruamel.yaml.clib that is the
    C parser (the pure-Python one took most of the time of reading a short run's bag)."""
    from ruamel.yaml import YAML

    assert YAML(typ='safe').Parser.__name__ == 'CParser'
