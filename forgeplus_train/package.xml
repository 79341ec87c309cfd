<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>forgeplus_train</name>
  <version>0.1.0</version>
  <description>Training of the learned skills of FORGE-plus: behaviour cloning with DAgger on the scripted teacher, weight soups, the input-skip release head, and the retraining pipeline (no ROS).</description>
  <maintainer email="dev@forgeplus.dev">forgeplus developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>forgeplus_sim</exec_depend>
  <exec_depend>forgeplus_control</exec_depend>
  <exec_depend>forgeplus_eval</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
