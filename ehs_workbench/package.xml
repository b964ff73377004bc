<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ehs_workbench</name>
  <version>0.1.0</version>
  <description>The control engineer's bench for ehs_ppc, without ROS: scenarios, the offline closed loop, metrics, the latency model, rosbag2 MCAP bags, analysis, plots and robustness campaigns.</description>
  <maintainer email="maintainers@ehs-ppc.org">ehs_ppc maintainers</maintainer>
  <license>Apache-2.0</license>
  <url type="repository">https://github.com/ehs-ppc/ehs_ppc</url>

  <exec_depend>ehs_runtime</exec_depend>
  <exec_depend>ehs_observers</exec_depend>
  <exec_depend>ehs_planner</exec_depend>
  <exec_depend>ehs_controller</exec_depend>
  <exec_depend>ehs_hardware</exec_depend>
  <exec_depend>ehs_plant</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-distributed-pip</exec_depend>
  <exec_depend>python3-pyarrow-pip</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-cma-pip</exec_depend>
  <exec_depend>python3-cycler</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
