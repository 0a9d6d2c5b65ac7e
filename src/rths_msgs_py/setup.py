"""ament_python package rths_msgs_py."""

import re
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = 'rths_msgs_py'
VERSION = re.findall(
    r'<version>(.+?)</version>', Path(__file__).with_name('package.xml').read_text()
)[0]
"""The version is package.xml's (the one colcon reads); the four packages share it."""

setup(
    name=PACKAGE,
    version=VERSION,
    packages=find_packages(exclude=['test']),
    package_data={PACKAGE: ['py.typed', 'runtime/fastdds_profile.xml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
    ],
    install_requires=[
        'control',
        'numpy',
        'scipy',
        'pyyaml',
        'ros-jazzy-rclpy',
        'ros-jazzy-common-interfaces',
    ],
    zip_safe=False,
    maintainer='rths maintainers',
    maintainer_email='maintainers@rths.invalid',
    description=(
        'RTHS message contract: topics, standard types, SI units, step indices, QoS, numpy.'
    ),
    license='Apache-2.0',
    python_requires='>=3.11',
    entry_points={
        'console_scripts': [],
    },
)
