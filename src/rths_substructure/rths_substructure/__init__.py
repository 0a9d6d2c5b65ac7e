"""rths_substructure: the loop's master, and the experiment around it.

Pure cores: :mod:`rths_substructure.dynamics` (frames, integrators, signals),
:mod:`rths_substructure.experiment.in_process` (the whole loop in one process),
:mod:`rths_substructure.analysis.run` (delay and RMS error from a bag, as the typed results
and metric registry of :mod:`rths_substructure.analysis.results`). ROS nodes:
:mod:`rths_substructure.nodes.substructure` (substructure) and
:mod:`rths_substructure.nodes.recorder` (rosbag2 recorder). The ``rths`` tool is
:mod:`rths_substructure.cli.main`, its process launcher :mod:`rths_substructure.graph.launch`.
"""
