<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>catenary_ros</name>
  <version>0.1.0</version>
  <description>
    Live finite-element simulation of a railway overhead contact line (catenary) and pantograph,
    published over ROS 2 (contact force, uplift, wire profile), with actuator-force input for
    active pantographs, MCAP recording and replay.
  </description>
  <maintainer email="catenary_ros@example.com">catenary_ros developers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS packages used by the nodes -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <!-- launch/sim.launch.py -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <!-- Python libraries (rosdep keys) -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- The MCAP writer/reader (PyPI: mcap, mcap-ros2-support). Not packaged by Ubuntu 24.04; rosdep
       resolves it through pip. If your rosdep sources lack this key, run
       `pip install mcap mcap-ros2-support` (see README, Install). -->
  <exec_depend>python3-mcap-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
