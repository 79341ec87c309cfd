<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>forgeplus_sim</name>
  <version>0.1.0</version>
  <description>MuJoCo world of FORGE-plus: Franka Panda with Franka hand or Robotiq 2F-140, gear insertion and bottle placement, sensing, disturbances, physical staging.</description>
  <maintainer email="dev@forgeplus.dev">forgeplus developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-jsonschema</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>forgeplus_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
