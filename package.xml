<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>bubble_ros</name>
  <version>0.1.0</version>
  <description>Interactive blow and burst of giant soap bubbles (Kim and Park 2017) as a ROS 2 node graph:
    skeleton publisher, wand stabilizer, mass-spring soap-film simulator and a Rerun visualiser.</description>
  <maintainer email="bubble-ros@example.org">bubble_ros engineers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every third-party import of bubble_ros/ has a key here (tests/test_packaging.py checks it). The keys are
       ROS packages of Jazzy or entries of ros/rosdistro rosdep/python.yaml. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>bubble_ros_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <!-- rerun-sdk and mcap have no rosdep key; rosbags has only a pip key (python3-rosbags-pip), which rosdep
       cannot install into Ubuntu 24.04's externally managed Python. All three, pinned, come from
       requirements-runtime.txt (README, "Building with colcon"). -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
