"""The ROS-free geometry of the graph: frames, rotations (1), (2), (9), the camera model (3)-(5),
geolocation on flat ground and the camera's footprint (8), and the pose-change rule.

Cores may import this subpackage (and only this one) of :mod:`uav_msgs_py`.
"""
