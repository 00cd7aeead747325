"""ament_python package uav_tracker: installs with colcon (ROS 2 workspace) and with plain pip."""

from setuptools import setup

package_name = 'uav_tracker'

setup(
    name=package_name,
    python_requires='>=3.10',
    # ROS packages: package.xml only (setup.cfg says why)
    install_requires=['setuptools', 'numpy', 'scipy', 'uav_msgs_py'],
    description='Target geolocation (eq. 8) and the per-target EKF (eqs. 10-12) of Farmani, Sun and Pack (DSCC 2014); tracker_node.',
    entry_points={
        'console_scripts': [
            'tracker_node = uav_tracker.tracker_node:main',
        ],
    },
)
