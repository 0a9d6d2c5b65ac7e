"""rths_compensator: actuator delay compensators for RTHS.

Pure cores: :mod:`rths_compensator.filters` (streaming discrete filters),
:mod:`rths_compensator.compensators` (the compensator types and their construction) and
:mod:`rths_compensator.metrics` (delay and RMS error). The ROS node is
:mod:`rths_compensator.node`.
"""
