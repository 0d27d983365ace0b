<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ftc_tools</name>
  <version>0.1.0</version>
  <description>Command line (scripts/ftc): run scenarios through the node graph, record MCAP bags (rosbag2 layout), metrics, replay and offline reprocessing.</description>
  <maintainer email="maintainers@ftc-path-following.org">FTC path following maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ftc_msgs</exec_depend>
  <exec_depend>ftc_common</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>vehicle_sim</exec_depend>
  <exec_depend>ftc_observer</exec_depend>
  <exec_depend>ftc_controller</exec_depend>
  <exec_depend>ftc_allocator</exec_depend>
  <exec_depend>fault_monitor</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- rosbags: no Debian package; python3-rosbags-pip makes rosdep install it with pip
       (set PIP_BREAK_SYSTEM_PACKAGES=1 on Ubuntu 24.04); the tested version is pinned in
       requirements/system-ros-extra.txt. -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- threadpoolctl (ftc_tools.campaign) has no rosdep key: a pip requirement, pinned in
       requirements/system-ros-extra.txt (Debian/Ubuntu python3-sklearn, for fault_monitor,
       pulls it in as well). -->

  <!-- ftc_tools.ros_testing (public name ftc_tools.testing) is a pytest plugin (entry point pytest11) shipped to users -->
  <!-- distributed (ftc_tools.dask_backend: the dask backend of scripts/ftc campaign) is an
       optional extra, not a dependency: pinned in requirements/cluster.txt, installed by
       scripts/setup with-cluster or on the first use of the backend in the project's venv -->
  <exec_depend>python3-pytest</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
