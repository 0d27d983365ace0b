"""Topic and service names of the node graph: the one place they are spelled.

Every node, the recorder, the replay tool and the tests import these constants. QoS profiles
live beside them in :mod:`ftc_common.ros_io` (which needs rclpy).
"""
from __future__ import annotations

from typing import Final

CLOCK: Final = "/clock"
DIAGNOSTICS: Final = "/diagnostics"

# simulator outputs
GROUND_TRUTH_ODOM: Final = "/ground_truth/odom"                        # nav_msgs/Odometry
GROUND_TRUTH_PATH_MEASUREMENT: Final = "/ground_truth/path_measurement"  # ftc_msgs/PathMeasurement
IMU: Final = "/sensors/imu"                                            # sensor_msgs/Imu
PATH_MEASUREMENT: Final = "/sensors/path_measurement"                  # ftc_msgs/PathMeasurement
ACTUATOR_STATE: Final = "/sensors/actuator_state"                      # ftc_msgs/ActuatorState
SENSED_ODOM: Final = "/sensors/odom"        # nav_msgs/Odometry: GNSS pose, velocity (speed, course), gyro
REFERENCE_PATH: Final = "/reference/path"                              # nav_msgs/Path, transient local
FAULT_EVENTS: Final = "/faults/events"                                 # ftc_msgs/FaultEvent
FAULT_INJECT: Final = "/faults/inject"                                 # ftc_msgs/FaultEvent (topic form)
FAULT_INJECT_SERVICE: Final = "/vehicle_sim/inject_fault"              # ftc_msgs/srv/InjectFault
SIM_DONE: Final = "/vehicle_sim/done"                                  # std_msgs/Header, transient local
# start-up: each node's matched endpoints, JSON (ftc_common.ros_io.MatchReporter), transient local
GRAPH_MATCHES: Final = "/ftc/graph_matches"                            # std_msgs/String
# transforms (REP 105: map -> odom -> base_link, map -> base_link_truth, base_link -> wheel_*),
# one geometry_msgs/TransformStamped per transform (no tf2_msgs package in the venv: not /tf,
# whose type tf2 tools expect to be tf2_msgs/TFMessage); frames: vehicle_sim.sim_io
TF: Final = "/vehicle_sim/tf"                  # geometry_msgs/TransformStamped, every sample
TF_STATIC: Final = "/vehicle_sim/tf_static"    # geometry_msgs/TransformStamped, transient local

# estimator / controller outputs
STATE_ESTIMATE: Final = "/ftc/state_estimate"                          # ftc_msgs/StateEstimate
FAULT_ESTIMATE: Final = "/ftc/fault_estimate"                          # ftc_msgs/FaultEstimate
UPPER_COMMAND: Final = "/ftc/upper_command"                            # ftc_msgs/UpperLayerCommand
MONITOR_STATUS: Final = "/ftc/monitor_status"                          # ftc_msgs/MonitorStatus
# timed execution: the stamps of the inputs each stage output was computed from (stage_node)
STAGE_INPUTS: Final = "/ftc/stage_inputs"                              # ftc_msgs/StageInputs

# the controllers' actuator commands (each stamped with the measurement it answers)
FRONT_STEER_CMD: Final = "/cmd/front_steer"                            # ftc_msgs/SteeringCommand
REAR_STEER_CMD: Final = "/cmd/rear_steer"                              # ftc_msgs/RearSteerCommand
WHEEL_TORQUE_CMD: Final = "/cmd/wheel_torques"                         # ftc_msgs/WheelTorques
# the vehicle's command inputs: what the command gate (ftc_controller.command_gate_node)
# passes on from the controllers' commands above, or its safe command when they fall silent
VEHICLE_FRONT_STEER_CMD: Final = "/vehicle/cmd/front_steer"            # ftc_msgs/SteeringCommand
VEHICLE_REAR_STEER_CMD: Final = "/vehicle/cmd/rear_steer"              # ftc_msgs/RearSteerCommand
VEHICLE_WHEEL_TORQUE_CMD: Final = "/vehicle/cmd/wheel_torques"         # ftc_msgs/WheelTorques
#: controller command topic -> the vehicle command topic the gate publishes it on
GATED: Final[dict[str, str]] = {FRONT_STEER_CMD: VEHICLE_FRONT_STEER_CMD,
                                REAR_STEER_CMD: VEHICLE_REAR_STEER_CMD,
                                WHEEL_TORQUE_CMD: VEHICLE_WHEEL_TORQUE_CMD}

#: ROS type name of every topic above (what the recorder subscribes to and replay expects).
TOPIC_TYPES: Final[dict[str, str]] = {
    CLOCK: "rosgraph_msgs/msg/Clock",
    DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
    GROUND_TRUTH_ODOM: "nav_msgs/msg/Odometry",
    GROUND_TRUTH_PATH_MEASUREMENT: "ftc_msgs/msg/PathMeasurement",
    IMU: "sensor_msgs/msg/Imu",
    PATH_MEASUREMENT: "ftc_msgs/msg/PathMeasurement",
    ACTUATOR_STATE: "ftc_msgs/msg/ActuatorState",
    SENSED_ODOM: "nav_msgs/msg/Odometry",
    REFERENCE_PATH: "nav_msgs/msg/Path",
    FAULT_EVENTS: "ftc_msgs/msg/FaultEvent",
    SIM_DONE: "std_msgs/msg/Header",
    GRAPH_MATCHES: "std_msgs/msg/String",
    TF: "geometry_msgs/msg/TransformStamped",
    TF_STATIC: "geometry_msgs/msg/TransformStamped",
    STATE_ESTIMATE: "ftc_msgs/msg/StateEstimate",
    FAULT_ESTIMATE: "ftc_msgs/msg/FaultEstimate",
    UPPER_COMMAND: "ftc_msgs/msg/UpperLayerCommand",
    MONITOR_STATUS: "ftc_msgs/msg/MonitorStatus",
    STAGE_INPUTS: "ftc_msgs/msg/StageInputs",
    FRONT_STEER_CMD: "ftc_msgs/msg/SteeringCommand",
    REAR_STEER_CMD: "ftc_msgs/msg/RearSteerCommand",
    WHEEL_TORQUE_CMD: "ftc_msgs/msg/WheelTorques",
    VEHICLE_FRONT_STEER_CMD: "ftc_msgs/msg/SteeringCommand",
    VEHICLE_REAR_STEER_CMD: "ftc_msgs/msg/RearSteerCommand",
    VEHICLE_WHEEL_TORQUE_CMD: "ftc_msgs/msg/WheelTorques",
}

#: Topics published once and kept for late joiners (transient local durability).
LATCHED: Final = frozenset({REFERENCE_PATH, SIM_DONE, FAULT_EVENTS, TF_STATIC, GRAPH_MATCHES})
