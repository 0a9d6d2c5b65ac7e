"""rths_compensator: actuator delay compensators for RTHS.

Pure cores (numpy/scipy, no rclpy): :mod:`rths_compensator.registry` (the compensator types and
how a specification is built), :mod:`rths_compensator.compensators` (one module per type),
:mod:`rths_compensator.design` (the design record and the FIR problem of Eqs. 6-14),
:mod:`rths_compensator.identification` (ARX by BIC, Section 4), :mod:`rths_compensator.runtime`
(the streaming filter and the bumpless switch) and :mod:`rths_compensator.metrics` (delay,
Eq. 17, and RMS error, Eq. 18). The ROS node is :mod:`rths_compensator.node`; it depends on
:mod:`rths_msgs_py` only, not on the simulator.
"""
