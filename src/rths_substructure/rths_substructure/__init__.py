"""rths_substructure: the loop's master, and the experiment around it.

Pure cores: :mod:`rths_substructure.signals` (desired-displacement signals),
:mod:`rths_substructure.loop` (the whole loop in one process), :mod:`rths_substructure.analysis`
(delay and RMS error from a bag). ROS nodes: :mod:`rths_substructure.node` (substructure) and
:mod:`rths_substructure.recorder_node` (rosbag2 recorder). The ``rths`` tool is
:mod:`rths_substructure.cli`, its process launcher :mod:`rths_substructure.launch`.
"""
