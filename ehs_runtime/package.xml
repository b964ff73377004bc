<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ehs_runtime</name>
  <version>0.1.0</version>
  <description>The foundation every ehs_ppc package stands on: the nominal model (Table 1 of the PPC paper) and its loader, the parameter mechanism, the node-graph contract (topics, QoS, stamps) and the shared ROS 2 node runtime.</description>
  <maintainer email="maintainers@ehs-ppc.org">ehs_ppc maintainers</maintainer>
  <license>Apache-2.0</license>
  <url type="repository">https://github.com/ehs-ppc/ehs_ppc</url>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>domain_coordinator</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
