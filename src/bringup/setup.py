"""ament_python package bringup: installs with colcon (ROS 2 workspace) and with plain pip."""

from setuptools import setup

package_name = 'bringup'

setup(
    name=package_name,
    python_requires='>=3.10',
    # ROS packages (rclpy, *_msgs) are declared in package.xml only (see uav_geoloc_sim/setup.py).
    install_requires=['setuptools', 'numpy', 'tqdm', 'rosbags', 'foxglove-sdk',
                      'uav_msgs_py', 'uav_tracker', 'uav_planner', 'uav_geoloc_sim'],
    description='Bring-up of the UAV geolocation node graph: run_all (one process per node, evaluation, summary), the rosbag2 recorder and the Foxglove bridge (live 3-D view).',
    entry_points={
        'console_scripts': [
            'run_all = bringup.run_all:main',
            'recorder = bringup.recorder:console_main',
            'foxglove_bridge = bringup.foxglove_bridge:console_main',
        ],
    },
)
