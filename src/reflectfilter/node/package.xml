<?xml version="1.0"?>
<!-- Lets roslaunch find the node: put this folder on ROS_PACKAGE_PATH
     (printed by "reflectfilter node" with its option package-path). -->
<package format="2">
  <name>reflectfilter</name>
  <version>0.1.0</version>
  <description>Live mirror and glass pre-filter for multi-echo lidar scans (3D-Reflection-Pre-Filter).</description>
  <maintainer email="reflectfilter@example.invalid">reflectfilter</maintainer>
  <license>MIT</license>
  <exec_depend>rospy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
</package>
