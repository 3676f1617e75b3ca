cmake_minimum_required(VERSION 3.16)
project(bubble_ros_msgs)

# The interface package of bubble_ros. msg/ is a symlink to the repository's top-level msg/,
# the one source of truth for the message definitions (also read by rosbags in bubble_ros.io.bags).
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

file(GLOB _msg_files RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}" "${CMAKE_CURRENT_SOURCE_DIR}/msg/*.msg")
list(SORT _msg_files)
rosidl_generate_interfaces(${PROJECT_NAME}
  ${_msg_files}
  DEPENDENCIES std_msgs geometry_msgs
)

# The ROS PyPI wheels export targets whose include path names the wheel builder's Python
# (/opt/python/cp3XX-cp3XX/include/python3.X). Point every such path at this build's Python.
find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module)
get_property(_imported DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(_target IN LISTS _imported)
  get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
  if(_dirs AND "${_dirs}" MATCHES "/opt/python/")
    list(FILTER _dirs EXCLUDE REGEX "^/opt/python/")
    list(APPEND _dirs ${Python3_INCLUDE_DIRS})
    set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_dirs}")
  endif()
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
