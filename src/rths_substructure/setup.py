"""ament_python package rths_substructure."""

import re
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = 'rths_substructure'
VERSION = re.findall(
    r'<version>(.+?)</version>', Path(__file__).with_name('package.xml').read_text()
)[0]
"""The version is package.xml's (the one colcon reads); the four packages share it."""

setup(
    name=PACKAGE,
    version=VERSION,
    packages=find_packages(exclude=['test']),
    package_data={PACKAGE: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
    ],
    install_requires=[
        'distributed',
        'foxglove-sdk',
        'h5py',
        'matplotlib',
        'mcap',
        'numpy',
        'openseespy',
        'pyyaml',
        'ros-jazzy-common-interfaces',
        'ros-jazzy-rclpy',
        'rosbags',
        'ruamel.yaml.clib',  # rosbags' metadata reader: the C parser
        'scipy',
        'tqdm',
        'rths_actuator_sim',
        'rths_compensator',
        'rths_msgs_py',
    ],
    zip_safe=False,
    maintainer='rths maintainers',
    maintainer_email='maintainers@rths.invalid',
    description=('RTHS numerical substructure, recorder, launcher, analysis and the rths tool.'),
    license='Apache-2.0',
    python_requires='>=3.11',
    entry_points={
        'console_scripts': [
            'rths = rths_substructure.cli.main:main',
            'substructure = rths_substructure.nodes.substructure:main',
            'recorder = rths_substructure.nodes.recorder:main',
            'loop_container = rths_substructure.nodes.container:main',
        ],
    },
)
