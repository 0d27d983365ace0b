cmake_minimum_required(VERSION 3.8)
project(ftc_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/WheelValues.msg"
  "msg/StateEstimate.msg"
  "msg/FaultEstimate.msg"
  "msg/UpperLayerCommand.msg"
  "msg/SteeringCommand.msg"
  "msg/WheelTorques.msg"
  "msg/RearSteerCommand.msg"
  "msg/MonitorStatus.msg"
  "msg/PathMeasurement.msg"
  "msg/ActuatorState.msg"
  "msg/FaultEvent.msg"
  "msg/StageInputs.msg"
  "srv/InjectFault.srv"
  DEPENDENCIES std_msgs builtin_interfaces
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
