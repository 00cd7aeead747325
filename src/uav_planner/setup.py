"""ament_python package uav_planner: installs with colcon (ROS 2 workspace) and with plain pip."""

from setuptools import setup

package_name = 'uav_planner'

setup(
    name=package_name,
    python_requires='>=3.10',
    # ROS packages: package.xml only (setup.cfg says why)
    install_requires=['setuptools', 'numpy', 'scipy', 'uav_msgs_py', 'uav_tracker'],
    description='Gimbal manager (Dynamic Weighted Graph, eq. 17, and MPC criterion, eq. 18) and UAV path planners (eqs. 19-23, Method 1 and more); gimbal_manager_node, path_planner_node.',
    entry_points={
        'console_scripts': [
            'gimbal_manager_node = uav_planner.gimbal_manager_node:main',
            'path_planner_node = uav_planner.path_planner_node:main',
        ],
    },
)
