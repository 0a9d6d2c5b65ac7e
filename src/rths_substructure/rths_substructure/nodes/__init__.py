"""The ROS 2 nodes of this package: substructure (loop master), recorder, loop container."""
