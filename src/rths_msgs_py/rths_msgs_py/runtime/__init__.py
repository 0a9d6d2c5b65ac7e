"""The ROS 2 side every node shares: QoS, parameter declaration, the loop thread, the wire codec."""
