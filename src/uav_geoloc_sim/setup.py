"""ament_python package uav_geoloc_sim: installs with colcon (ROS 2 workspace) and with plain pip."""

from pathlib import Path

from setuptools import find_packages, setup

package_name = 'uav_geoloc_sim'
HERE = Path(__file__).resolve().parent

# Scenario files ship twice: as package data (read with importlib.resources, works with
# pip and colcon alike) and under share/uav_geoloc_sim/scenarios (the ROS convention).
SCENARIOS = sorted(
    str(p.relative_to(HERE)) for p in (HERE / package_name / 'scenarios').glob('*.yaml')
)

setup(
    name=package_name,
    python_requires='>=3.10',
    # scenarios/ holds data only; listed as a package so that setuptools ships it
    # without a deprecation warning
    packages=find_packages(exclude=['test', 'test.*']) + [package_name + '.scenarios'],
    package_data={package_name + '.scenarios': ['*.yaml']},
    include_package_data=True,
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/scenarios', SCENARIOS),
    ],
    # ROS packages: package.xml only (setup.cfg says why)
    install_requires=[
        'setuptools',
        'numpy',
        'scipy',
        'PyYAML',
        'matplotlib',
        'tqdm',
        'psutil',
        'rosbags',
        'mcap',
        'distributed',
        'uav_msgs_py',
        'uav_tracker',
        'uav_planner',
    ],
    description='Simulated world (moving targets, fixed-wing UAV, camera-gimbal sensor, navigation noise), scenarios, world_node and sensor_node, and the study harness: in-process pipeline, Monte Carlo experiment, bag analysis, figures.',
    entry_points={
        'console_scripts': [
            'world_node = uav_geoloc_sim.world_node:main',
            'sensor_node = uav_geoloc_sim.sensor_node:main',
            'tf_node = uav_geoloc_sim.tf_node:main',
        ],
    },
)
