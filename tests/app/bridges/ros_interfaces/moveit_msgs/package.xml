<?xml version="1.0"?>
<package format="3">
  <name>moveit_msgs</name>
  <version>2.6.0</version>
  <description>Test-only subset of MoveIt 2's moveit_msgs (DisplayTrajectory and the messages it holds, with their Jazzy fields), for sloshless's strict rosbridge test of the MoveIt relay</description>
  <maintainer email="sloshless@example.com">sloshless</maintainer>
  <license>BSD-3-Clause</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>std_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>trajectory_msgs</depend>
  <depend>shape_msgs</depend>
  <depend>object_recognition_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>
  <export><build_type>ament_cmake</build_type></export>
</package>
