<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rths_substructure</name>
  <version>0.4.0</version>
  <description>RTHS numerical substructure (loop master), recorder, launcher, analysis and the rths tool.</description>
  <maintainer email="maintainers@rths.invalid">rths maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rths_msgs_py</exec_depend>
  <exec_depend>rths_compensator</exec_depend>
  <exec_depend>rths_actuator_sim</exec_depend>
  <exec_depend>python3-distributed</exec_depend>
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>
  <exec_depend>python3-h5py</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-openseespy-pip</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-ruamel.yaml.clib-pip</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
