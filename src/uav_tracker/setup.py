"""ament_python package uav_tracker: installs with colcon (ROS 2 workspace) and with plain pip."""

from setuptools import find_packages, setup

package_name = 'uav_tracker'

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
    install_requires=['setuptools', 'numpy', 'scipy', 'uav_msgs_py'],
    zip_safe=True,
    maintainer='uav-geoloc maintainers',
    maintainer_email='uav-geoloc@example.com',
    description='Target geolocation (eq. 8) and the per-target EKF (eqs. 10-12) of Farmani, Sun and Pack (DSCC 2014); tracker_node.',
    license='Apache-2.0',
    python_requires='>=3.10',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'tracker_node = uav_tracker.tracker_node:main',
        ],
    },
)
