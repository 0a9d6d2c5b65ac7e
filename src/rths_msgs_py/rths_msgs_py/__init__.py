"""rths_msgs_py: what every rths package shares.

Pure (no ``rclpy``): :mod:`rths_msgs_py.contract` (topics, units, step indices and stamps),
:mod:`rths_msgs_py.params` (parameters as data), :mod:`rths_msgs_py.files`,
:mod:`rths_msgs_py.errors` (``RthsError``, ``ExitCode``), :mod:`rths_msgs_py.arrays` and
:mod:`rths_msgs_py.models` (plant models and their registry, the ARX model). The ROS side:
:mod:`rths_msgs_py.runtime` (QoS, parameter declaration, the loop thread, the wire codec,
process settings).
"""
