<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ehs_bringup</name>
  <version>0.1.0</version>
  <description>Launcher, scenarios, offline closed-loop simulator, MCAP bag recorder and analysis (paper metrics tables and figures) for ehs_ppc.</description>
  <maintainer email="maintainers@ehs-ppc.org">ehs_ppc maintainers</maintainer>
  <license>Apache-2.0</license>
  <url type="repository">https://github.com/ehs-ppc/ehs_ppc</url>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ehs_plant</exec_depend>
  <exec_depend>ehs_observers</exec_depend>
  <exec_depend>ehs_planner</exec_depend>
  <exec_depend>ehs_controller</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-cycler</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>domain_coordinator</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-pyarrow</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-dask</exec_depend>
  <exec_depend>python3-distributed</exec_depend>
  <!-- foxglove-sdk (PyPI, pinned in requirements.txt): the live view's WebSocket server -->
  <exec_depend>foxglove-sdk</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
