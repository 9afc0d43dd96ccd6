<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>eha</name>
  <version>0.1.0</version>
  <description>Virtual electro-hydrostatic actuator (FPVM-EHA): nonlinear model with refeeding
    circuit and Stribeck friction, fixed and gain-variable PID, as ROS 2 nodes.</description>
  <maintainer email="eha-dev@example.com">EHA virtual actuator developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- rosbags (bag files without rosbag2) is on PyPI only: pip install rosbags -->
  <!-- python-control (the linear model's Bode data of eha datasheet) too: pip install control -->
  <!-- eha study: pip install dask distributed pyarrow tqdm (rosdep: python3-dask python3-distributed python3-pyarrow python3-tqdm) -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <!-- the independent bag reader of the tests is on PyPI only: pip install mcap mcap-ros2-support -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
