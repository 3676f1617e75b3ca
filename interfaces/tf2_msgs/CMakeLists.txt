cmake_minimum_required(VERSION 3.16)
project(tf2_msgs)

# tf2_msgs/msg/TFMessage of ROS 2 Jazzy, for the virtual environment of scripts/setup_env.sh only (PyPI has no
# wheel of it). Only TFMessage: bubble_ros publishes /tf_static and needs none of tf2's errors, services or actions.
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

# As in bubble_ros_msgs: the ROS PyPI wheels export include paths of the wheel builder's Python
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
