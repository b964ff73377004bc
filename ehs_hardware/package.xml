<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ehs_hardware</name>
  <version>0.1.0</version>
  <description>The real actuator side of ehs_ppc: the actuator contract, its backends and safety supervisor, the I/O board protocol, link and calibration, and the valve driver node.</description>
  <maintainer email="maintainers@ehs-ppc.org">ehs_ppc maintainers</maintainer>
  <license>Apache-2.0</license>
  <url type="repository">https://github.com/ehs-ppc/ehs_ppc</url>

  <exec_depend>ehs_runtime</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
