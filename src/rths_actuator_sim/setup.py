"""ament_python package rths_actuator_sim."""

from setuptools import find_packages, setup

PACKAGE = 'rths_actuator_sim'

setup(
    name=PACKAGE,
    version='0.3.0',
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
    python_requires='>=3.10',
    entry_points={
        'console_scripts': [
            'actuator_sim = rths_actuator_sim.node:main',
        ],
    },
)
