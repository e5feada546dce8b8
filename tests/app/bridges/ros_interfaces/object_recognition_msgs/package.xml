<?xml version="1.0"?>
<package format="3">
  <name>object_recognition_msgs</name>
  <version>2.0.0</version>
  <description>Test-only subset of object_recognition_msgs (ObjectType, which moveit_msgs/CollisionObject holds), for sloshless's strict rosbridge test of the MoveIt relay</description>
  <maintainer email="sloshless@example.com">sloshless</maintainer>
  <license>BSD-3-Clause</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>
  <export><build_type>ament_cmake</build_type></export>
</package>
