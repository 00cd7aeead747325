"""ament_python package uav_msgs_py: installs with colcon (ROS 2 workspace) and with plain pip."""

from setuptools import find_packages, setup

package_name = 'uav_msgs_py'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    # ROS packages (rclpy, *_msgs) are declared in package.xml only: from PyPI they are
    # ros-jazzy-* wheels (pinned in requirements.txt), under a system ROS install they are
    # not pip distributions at all, so no name here would be right for both.
    install_requires=['setuptools', 'numpy', 'PyYAML', 'rosbags'],
    zip_safe=True,
    maintainer='uav-geoloc maintainers',
    maintainer_email='uav-geoloc@example.com',
    description='Shared language of the UAV geolocation node graph: pure-numpy geometry (NED/ENU frames, rotations, camera model), topic names, QoS profiles and message <-> numpy conversions.',
    license='Apache-2.0',
    python_requires='>=3.10',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
        ],
    },
)
