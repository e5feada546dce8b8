# The messages of MoveIt 2's moveit_msgs that DisplayTrajectory holds (their Jazzy fields), so that
# a ROS 2 rosbridge server can convert moveit_msgs/DisplayTrajectory. Built by ../setup_overlay.sh
# (after object_recognition_msgs, against the pip trajectory_msgs and shape_msgs).
cmake_minimum_required(VERSION 3.8)
project(moveit_msgs)
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
set(deps std_msgs geometry_msgs sensor_msgs trajectory_msgs shape_msgs object_recognition_msgs)
foreach(dep IN LISTS deps)
  find_package(${dep} REQUIRED)
endforeach()
rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/AttachedCollisionObject.msg"
  "msg/CollisionObject.msg"
  "msg/DisplayTrajectory.msg"
  "msg/RobotState.msg"
  "msg/RobotTrajectory.msg"
  DEPENDENCIES ${deps})
# The pip wheels' rosidl_generator_py targets give the include folders of the Python they were
# built with (/opt/python/cp311-cp311/..., absent here), which CMake refuses: keep only the folders
# that exist (this build's Python and NumPy headers come from rosidl_generator_py's own targets).
get_property(imported DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(target IN LISTS imported)
  get_target_property(dirs ${target} INTERFACE_INCLUDE_DIRECTORIES)
  if(dirs)
    set(kept)
    foreach(dir IN LISTS dirs)
      if(EXISTS "${dir}" OR dir MATCHES "^\\$<")
        list(APPEND kept "${dir}")
      endif()
    endforeach()
    set_target_properties(${target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${kept}")
  endif()
endforeach()
ament_export_dependencies(rosidl_default_runtime ${deps})
ament_package()
