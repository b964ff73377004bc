<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ehs_bringup</name>
  <version>0.1.0</version>
  <description>Bring-up of the ehs_ppc node graph: the launcher, the composed container, the board bring-up, the MCAP recorder, the live view, the monitor and the study command.</description>
  <maintainer email="maintainers@ehs-ppc.org">ehs_ppc maintainers</maintainer>
  <license>Apache-2.0</license>
  <url type="repository">https://github.com/ehs-ppc/ehs_ppc</url>

  <exec_depend>ehs_runtime</exec_depend>
  <exec_depend>ehs_observers</exec_depend>
  <exec_depend>ehs_planner</exec_depend>
  <exec_depend>ehs_controller</exec_depend>
  <exec_depend>ehs_hardware</exec_depend>
  <exec_depend>ehs_plant</exec_depend>
  <exec_depend>ehs_workbench</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>domain_coordinator</exec_depend>
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
