<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>forgeplus_control</name>
  <version>0.1.0</version>
  <description>Fast layer of FORGE-plus: ForceClamp, impedance control, failure detector, recovery primitives, episode state machine (ROS-free core of the control node).</description>
  <maintainer email="dev@forgeplus.dev">forgeplus developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>forgeplus_sim</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>forgeplus_interfaces</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
