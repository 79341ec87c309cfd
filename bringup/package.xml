<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>forgeplus_bringup</name>
  <version>0.1.0</version>
  <description>Plain-Python orchestration of the FORGE-plus node graph (instead of launch files): DDS confinement, starting and stopping nodes, per-node logs.</description>
  <maintainer email="dev@forgeplus.dev">forgeplus developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>forgeplus_interfaces</exec_depend>
  <exec_depend>forgeplus_sim</exec_depend>
  <exec_depend>forgeplus_control</exec_depend>
  <exec_depend>forgeplus_llm</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
