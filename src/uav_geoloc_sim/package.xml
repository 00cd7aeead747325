<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>uav_geoloc_sim</name>
  <version>0.1.0</version>
  <description>Simulated world (moving targets, fixed-wing UAV, camera-gimbal sensor, navigation noise), scenarios, world_node and sensor_node, and the study harness: in-process pipeline, Monte Carlo experiment, bag analysis, figures.</description>
  <maintainer email="uav-geoloc@example.com">uav-geoloc maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>uav_msgs_py</exec_depend>
  <exec_depend>uav_tracker</exec_depend>
  <exec_depend>uav_planner</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-psutil</exec_depend>

  <!-- rosbags (bag writing/reading), mcap and dask/distributed (Monte Carlo scale-out) have no
       rosdep keys: they come from requirements.txt (pip) in every set-up path. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
