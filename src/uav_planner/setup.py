"""ament_python package uav_planner: installs with colcon (ROS 2 workspace) and with plain pip."""

from setuptools import find_packages, setup

package_name = 'uav_planner'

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
    install_requires=['setuptools', 'numpy', 'scipy', 'uav_msgs_py', 'uav_tracker'],
    zip_safe=True,
    maintainer='uav-geoloc maintainers',
    maintainer_email='uav-geoloc@example.com',
    description='Gimbal manager (Dynamic Weighted Graph, eq. 17, and MPC criterion, eq. 18) and UAV path planners (eqs. 19-23, Method 1 and more); gimbal_manager_node, path_planner_node.',
    license='Apache-2.0',
    python_requires='>=3.10',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'gimbal_manager_node = uav_planner.gimbal_manager_node:main',
            'path_planner_node = uav_planner.path_planner_node:main',
        ],
    },
)
