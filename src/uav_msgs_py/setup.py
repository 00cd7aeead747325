"""ament_python package uav_msgs_py: installs with colcon (ROS 2 workspace) and with plain pip."""

from setuptools import setup

package_name = 'uav_msgs_py'

setup(
    name=package_name,
    python_requires='>=3.10',
    # ROS packages: package.xml only (setup.cfg says why)
    install_requires=['setuptools', 'numpy', 'PyYAML', 'rosbags'],
    description='Shared language of the UAV geolocation node graph: pure-numpy geometry (NED/ENU frames, rotations, camera model), topic names, QoS profiles and message <-> numpy conversions.',
    entry_points={
        'console_scripts': [
        ],
    },
)
