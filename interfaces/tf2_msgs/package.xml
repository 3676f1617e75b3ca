<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tf2_msgs</name>
  <version>0.36.0</version>
  <description>TFMessage of ROS 2 Jazzy's tf2_msgs (ros2/geometry2), built by scripts/setup_env.sh because PyPI has
    no ros-jazzy-tf2-msgs wheel. Same package and type name and the same definition (so the same type hash) as
    the distribution's: /tf_static from bubble_ros is read by RViz, Foxglove and tf2 as theirs. A colcon build
    on a system ROS 2 uses the distribution's tf2_msgs instead (README, "Building with colcon").</description>
  <maintainer email="bubble-ros@example.org">bubble_ros engineers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>geometry_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
