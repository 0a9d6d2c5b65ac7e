"""rths_actuator_sim: a simulated servo-hydraulic actuator driving a spring-mass specimen.

The pure core is :mod:`rths_actuator_sim.simulator` (numpy/scipy, no rclpy); the ROS node that
wraps it is :mod:`rths_actuator_sim.node`.
"""
