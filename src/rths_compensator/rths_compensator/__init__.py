"""rths_compensator: actuator delay compensators for RTHS.

Pure cores: :mod:`rths_compensator.runtime.filters` (streaming discrete filters),
:mod:`rths_compensator.design.compensators` (the compensator types and their construction) and
:mod:`rths_compensator.metrics` (delay and RMS error). The ROS node is
:mod:`rths_compensator.node`.
"""
