<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ftc_controller</name>
  <version>0.1.0</version>
  <description>Path tracking (path-relative errors from odometry and a published nav_msgs/Path) and path-following controllers: baseline follower, upper-layer sliding-mode controller (seed 000 eqs 17-22) and rear-steer flatness/backstepping control (seed 001).</description>
  <maintainer email="maintainers@ftc-path-following.org">FTC path following maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ftc_msgs</exec_depend>
  <exec_depend>ftc_common</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-scipy</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>vehicle_sim</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
