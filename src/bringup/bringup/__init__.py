"""Bring-up of the node graph: ``run_all`` (option checks, one process per node, evaluation, summary)
and the rosbag2 recorder."""
