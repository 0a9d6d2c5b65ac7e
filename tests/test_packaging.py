"""Each package is a valid ament_python package; colcon builds the workspace."""

from __future__ import annotations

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


def test_package_xml_lists_the_packages_imported():
    """A package's own rths imports appear as exec_depend in its package.xml."""
    for name in PACKAGES:
        xml = ET.parse(ROOT / 'src' / name / 'package.xml').getroot()
        depends = {e.text for e in xml.findall('exec_depend')}
        source = '\n'.join(p.read_text() for p in (ROOT / 'src' / name / name).glob('*.py'))
        for other in PACKAGES:
            if other != name and f'from {other}' in source:
                assert other in depends, f'{name} imports {other} but does not depend on it'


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
