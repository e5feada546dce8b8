# The one message of object_recognition_msgs that moveit_msgs needs (ObjectType), so that a ROS 2
# rosbridge server can convert moveit_msgs/DisplayTrajectory. Built by ../setup_overlay.sh.
cmake_minimum_required(VERSION 3.8)
project(object_recognition_msgs)
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
rosidl_generate_interfaces(${PROJECT_NAME} "msg/ObjectType.msg")
ament_export_dependencies(rosidl_default_runtime)
ament_package()
