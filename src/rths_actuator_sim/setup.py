"""ament_python package rths_actuator_sim."""

import re
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = 'rths_actuator_sim'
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
        'numpy',
        'ros-jazzy-rclpy',
        'ros-jazzy-common-interfaces',
        'rths_msgs_py',
        'scipy',
    ],
    zip_safe=False,
    maintainer='rths maintainers',
    maintainer_email='maintainers@rths.invalid',
    description=('Simulated servo-hydraulic actuator with a spring-mass specimen for RTHS.'),
    license='Apache-2.0',
    python_requires='>=3.11',
    entry_points={
        'console_scripts': [
            'actuator_sim = rths_actuator_sim.node:main',
        ],
    },
)
