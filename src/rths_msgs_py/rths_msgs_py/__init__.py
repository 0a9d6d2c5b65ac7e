"""rths_msgs_py: the message contract of the rths node graph.

See :mod:`rths_msgs_py.contract` for topics, units, step indices and stamps (pure Python) and
:mod:`rths_msgs_py.runtime.ros` for QoS profiles and message conversions (needs ``rclpy``).
"""
