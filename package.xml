<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>compass_walker</name>
  <version>0.1.0</version>
  <description>
    Planar compass-like biped (flat, semicircular and virtual-flat feet) after Asano and Luo,
    "Dynamic Analyses of Underactuated Virtual Passive Dynamic Walking": a simulator node,
    swappable controller nodes (passive, VPDW, CTR, UVPDW), online and offline analysis of
    generalized virtual gravity and specific resistance, and rosbag2-compatible MCAP recording.
  </description>
  <maintainer email="compass-walker@example.org">compass_walker developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <!-- Python runtime dependencies (requirements.txt pins the tested versions): rosdistro keys
       where rosdistro has one, else the *-pip keys of rosdep/compass_walker.yaml (add that file
       as a rosdep source: README, "Installing as a ROS 2 package"). llvmlite comes with numba. -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>
  <exec_depend>python3-imageio-ffmpeg-pip</exec_depend>
  <exec_depend>python3-dask-pip</exec_depend>
  <exec_depend>python3-distributed-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-websockets</test_depend>
  <test_depend>python3-rosbags-pip</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
