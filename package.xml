<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dot_assign_ros</name>
  <version>0.1.0</version>
  <description>
    Optimal-transport assignment of agents to moving targets, with linear-quadratic
    tracking control, run as a ROS 2 graph (simulator, assignment, controllers, recorder).
  </description>
  <maintainer email="dev@dot-assign.local">dot_assign_ros developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- pip-only keys that exist in rosdistro's rosdep/python.yaml -->
  <exec_depend>python-control-pip</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>
  <!--
    No rosdep key exists (rosdistro rosdep/*.yaml, checked 2026-08) for:
      POT (pip: pot), threadpoolctl (pip: threadpoolctl), mcap (pip: mcap; pulled in by
      mcap-ros2-support), Dask's scheduler (pip: distributed, which pulls in dask; runs
      `dot-assign study`), numba (pip: numba, the sparse assignment kernels; a python3-numba
      key was not verified against rosdistro), DAQP (pip: daqp, the safety filter's QP
      solver, core/safety.py; no python3-daqp key known). They are declared in setup.py install_requires and
      requirements.txt instead; declaring an unknown key here would make `rosdep install` fail.
    Not declared either: iproute2 (the `ip` command), which only the runner's virtual hosts
      (`GraphRun(hosts=...)`) and tests/test_multihost.py use (they skip without it), and which
      Debian and Ubuntu install by default.
  -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
