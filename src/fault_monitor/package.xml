<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fault_monitor</name>
  <version>0.1.0</version>
  <description>Residual-threshold fault monitor that switches in rear-wheel steering (seed 001) as a pure module and an rclpy node.</description>
  <maintainer email="maintainers@ftc-path-following.org">FTC path following maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ftc_msgs</exec_depend>
  <exec_depend>ftc_common</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-sklearn</exec_depend>

  <test_depend>ftc_controller</test_depend>
  <test_depend>ftc_observer</test_depend>
  <test_depend>vehicle_sim</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
