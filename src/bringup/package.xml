<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>bringup</name>
  <version>0.1.0</version>
  <description>Bring-up of the UAV geolocation node graph: run_all (option checks, one process per node, in-process evaluation, summary) and the rosbag2 recorder.</description>
  <maintainer email="uav-geoloc@example.com">uav-geoloc maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>uav_msgs_py</exec_depend>
  <exec_depend>uav_tracker</exec_depend>
  <exec_depend>uav_planner</exec_depend>
  <exec_depend>uav_geoloc_sim</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>

  <!-- rosbags (the recorder's bag writer) has no rosdep key: it comes from requirements.txt. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
