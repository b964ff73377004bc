<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ehs_plant</name>
  <version>0.1.0</version>
  <description>Simulated electro-hydraulic rotary actuator (eqs 1-4, Table 1 of the PPC paper, eq-60 disturbances, deviations and sensor effects), its node and the emulated I/O board.</description>
  <maintainer email="maintainers@ehs-ppc.org">ehs_ppc maintainers</maintainer>
  <license>Apache-2.0</license>
  <url type="repository">https://github.com/ehs-ppc/ehs_ppc</url>

  <exec_depend>ehs_runtime</exec_depend>
  <exec_depend>ehs_hardware</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>domain_coordinator</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
