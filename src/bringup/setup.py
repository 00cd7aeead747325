"""ament_python package bringup: installs with colcon (ROS 2 workspace) and with plain pip."""

from setuptools import find_packages, setup

package_name = 'bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    # ROS packages (rclpy, *_msgs) are declared in package.xml only (see uav_geoloc_sim/setup.py).
    install_requires=['setuptools', 'numpy', 'tqdm', 'rosbags', 'foxglove-sdk',
                      'uav_msgs_py', 'uav_tracker', 'uav_planner', 'uav_geoloc_sim'],
    zip_safe=True,
    maintainer='uav-geoloc maintainers',
    maintainer_email='uav-geoloc@example.com',
    description='Bring-up of the UAV geolocation node graph: run_all (one process per node, evaluation, summary), the rosbag2 recorder and the Foxglove bridge (live 3-D view).',
    license='Apache-2.0',
    python_requires='>=3.10',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'run_all = bringup.run_all:main',
            'recorder = bringup.recorder:console_main',
            'foxglove_bridge = bringup.foxglove_bridge:console_main',
        ],
    },
)
