"""The simulator's messages and commands, pure (no rclpy): one sample of the plant -> the
fields of what the simulator publishes, and a command message -> the plant's inputs.

The simulator node fills its (reused) rclpy messages with these functions and the headless
runner fills stand-ins of the same shape, so the two publish the same values by
construction. Every ``fill_*`` sets attributes on a message-shaped object (an rclpy message
or a ``types.SimpleNamespace`` tree with the same field names) and returns it.

Frames (REP 103/105): ``map`` -> ``odom`` -> ``base_link``. The path measurements and the
ground-truth odometry are in ``map``, the sensed odometry in ``odom`` (its child frame
``base_link``, the transform odom -> base_link it carries is published as TF too), IMU and
actuator state in ``base_link``. map -> odom is the identity, static: the simulator's sensed
pose is GNSS-like (noisy but drift-free, no dead reckoning), so the two frames coincide and
odom -> base_link is that sensed pose. The true pose is a frame of its own, map ->
``base_link_truth`` (the ground-truth odometry's child frame), so the TF tree stays a tree; and
static ``base_link`` -> ``wheel_<name>`` frames mark the wheel centres
(ftc_common.vehicle.wheel_positions; not turned by the steering: four more messages a sample
measured about twice the cost of the two dynamic ones, and the angles are plotted from
/sensors/actuator_state anyway). Heading as the quaternion z = sin(psi/2), w = cos(psi/2)
(planar).

TF goes out as geometry_msgs/TransformStamped messages, one per transform (the dynamic ones
stamped t_k, like the sample they come from, at the simulator's ``tf_rate_hz``, 20 Hz by
default: a viewer needs no more, and at every sample they were a third of the messages),
on ``topics.TF`` and ``topics.TF_STATIC``, not as
tf2_msgs/TFMessage on /tf: tf2_msgs has no PyPI package for the venv this project runs in,
and Foxglove's and Lichtblick's 3D panel take TransformStamped as transforms on any topic.
Only the simulator node publishes TF (fill_tf, fill_static_tf); the headless runner has no use
for it.
"""
from __future__ import annotations

import math
from typing import Any

from ftc_common import topics
from ftc_common.reference_path import fill_path_message, path_measurement_fields, poses_of_path
from ftc_common.wheels import WHEELS
from vehicle_sim.plant import PlantInputs
from vehicle_sim.simulation import StepOutputs

G_ACC = 9.81
#: RearSteerCommand.TORQUE (ftc_msgs constant)
REAR_TORQUE_MODE = 1

#: What the simulator publishes every sample, in publication order (the controllers' inputs
#: first, so they can compute while the rest goes out), and the header frame of each.
#: What a vehicle gives (odometry first: the path tracker's input, so the path measurement
#: every controller waits for is computed while the rest goes out); the path-relative errors
#: are the path tracker's (ftc_controller.path_tracker), not the simulator's.
SAMPLE_TOPICS: tuple[tuple[str, str], ...] = (
    (topics.SENSED_ODOM, "odom"), (topics.IMU, "base_link"),
    (topics.ACTUATOR_STATE, "base_link"), (topics.CLOCK, ""),
    (topics.GROUND_TRUTH_PATH_MEASUREMENT, "map"), (topics.GROUND_TRUTH_ODOM, "map"))
#: The sample topics a stage may read (the rest is clock and ground truth, for metrics).
SENSOR_TOPICS: tuple[str, ...] = (topics.SENSED_ODOM, topics.IMU, topics.ACTUATOR_STATE)
#: Frames (see the module docstring).
MAP, ODOM, BASE_LINK, BASE_LINK_TRUTH = "map", "odom", "base_link", "base_link_truth"
WHEEL_FRAMES: tuple[str, ...] = tuple(f"wheel_{name}" for name in WHEELS)
#: child_frame_id of each odometry topic: the sensed one is odom -> base_link, the true one
#: map -> base_link_truth, as on TF.
ODOM_CHILD_FRAMES: dict[str, str] = {topics.SENSED_ODOM: BASE_LINK,
                                     topics.GROUND_TRUTH_ODOM: BASE_LINK_TRUTH}
#: The transforms published on topics.TF (at tf_rate_hz), (parent, child), in fill_tf's order.
TF_FRAMES: tuple[tuple[str, str], ...] = ((ODOM, BASE_LINK), (MAP, BASE_LINK_TRUTH))
#: The transforms published once on topics.TF_STATIC (transient local), (parent, child), in
#: fill_static_tf's order.
TF_STATIC_FRAMES: tuple[tuple[str, str], ...] = (
    (MAP, ODOM), *((BASE_LINK, wheel) for wheel in WHEEL_FRAMES))
#: The controllers' command topic -> the simulator's name for the command (``required_commands``).
CONTROLLER_COMMAND_TOPICS: dict[str, str] = {topics.FRONT_STEER_CMD: "front_steer",
                                             topics.REAR_STEER_CMD: "rear_steer",
                                             topics.WHEEL_TORQUE_CMD: "wheel_torques"}
#: The vehicle's command topic (what the simulator reads: the command gate's output) -> name.
COMMAND_TOPICS: dict[str, str] = {topics.GATED[t]: name for t, name in CONTROLLER_COMMAND_TOPICS.items()}
_NAMES = {**CONTROLLER_COMMAND_TOPICS, **COMMAND_TOPICS}


def fill_path_measurement(m: Any, proj: Any, speed: float, reference_speed: float) -> Any:
    """ftc_msgs/PathMeasurement of a path projection (ftc_common.paths.Projection; the fields
    of ftc_common.reference_path.path_measurement_fields, as the path tracker publishes them)."""
    for name, value in path_measurement_fields(proj, speed, reference_speed).items():
        setattr(m, name, value)
    return m


def fill_reference_path(msg: Any, path: Any, new_pose: Any) -> Any:
    """nav_msgs/Path ``msg`` (frame map) of the scenario's path: its knots as poses, each made
    by ``new_pose()`` (ftc_common.reference_path: what the path tracker rebuilds it from)."""
    return fill_path_message(msg, poses_of_path(path), new_pose, MAP)


def fill_imu(m: Any, meas: Any) -> Any:
    """sensor_msgs/Imu of the sensed heading, yaw rate and planar accelerations."""
    m.orientation.z, m.orientation.w = math.sin(meas.heading / 2), math.cos(meas.heading / 2)
    m.angular_velocity.z = meas.yaw_rate
    m.linear_acceleration.x, m.linear_acceleration.y = meas.ax, meas.ay
    m.linear_acceleration.z = G_ACC
    return m


def fill_odometry(m: Any, x: float, y: float, heading: float, vx: float, vy: float,
                  yaw_rate: float) -> Any:
    """nav_msgs/Odometry of a planar pose and body-frame velocity."""
    pose, twist = m.pose.pose, m.twist.twist
    pose.position.x, pose.position.y = x, y
    pose.orientation.z, pose.orientation.w = math.sin(heading / 2), math.cos(heading / 2)
    twist.linear.x, twist.linear.y = vx, vy
    twist.angular.z = yaw_rate
    return m


def fill_sensed_odometry(m: Any, meas: Any) -> Any:
    """The GNSS odometry: sensed position and heading; velocity from speed and course."""
    slip = meas.course - meas.heading       # velocity direction in the body frame
    return fill_odometry(m, meas.x, meas.y, meas.heading, meas.speed * math.cos(slip),
                         meas.speed * math.sin(slip), meas.yaw_rate)


def fill_transform(m: Any, x: float, y: float, yaw: float) -> Any:
    """geometry_msgs/TransformStamped's transform: planar translation and yaw (frames and stamp
    are the caller's)."""
    t, q = m.transform.translation, m.transform.rotation
    t.x, t.y = float(x), float(y)
    q.z, q.w = math.sin(yaw / 2), math.cos(yaw / 2)
    return m


def fill_tf(msgs: Any, out: StepOutputs, stamp: Any) -> Any:
    """Fill the TransformStamped messages of TF_FRAMES (a sequence in that order, frames set by
    the caller) with sample ``out``, each stamped ``stamp``: odom -> base_link the sensed pose,
    map -> base_link_truth the true pose."""
    meas, truth = out.measurement, out.truth
    odom, true = msgs
    fill_transform(odom, meas.x, meas.y, meas.heading)
    fill_transform(true, truth.x, truth.y, truth.heading)
    odom.header.stamp = true.header.stamp = stamp
    return msgs


def fill_static_tf(msgs: Any, stamp: Any, wheel_positions: Any) -> Any:
    """Fill the TransformStamped messages of TF_STATIC_FRAMES (in that order), each stamped
    ``stamp``: map -> odom the identity, base_link -> each wheel centre of ``wheel_positions``
    ((x_i, y_i) in WHEELS order, ftc_common.vehicle.wheel_positions)."""
    identity, *wheels = msgs
    fill_transform(identity, 0.0, 0.0, 0.0)
    for m, (x, y) in zip(wheels, wheel_positions, strict=True):
        fill_transform(m, x, y, 0.0)
    for m in msgs:
        m.header.stamp = stamp
    return msgs


def _fill_wheels(w: Any, values: Any) -> None:
    fl, fr, rl, rr = values.tolist() if hasattr(values, "tolist") else values
    w.front_left, w.front_right, w.rear_left, w.rear_right = \
        float(fl), float(fr), float(rl), float(rr)


def fill_actuator_state(m: Any, meas: Any, truth: Any) -> Any:
    """ftc_msgs/ActuatorState: sensed road-wheel angles and rates, wheel speeds, and the
    motors' torque estimates (the delivered torque + the sensors' motor_torque channel)."""
    m.front_steer_angle, m.front_steer_rate = meas.front_steer_angle, meas.front_steer_rate
    m.rear_steer_angle, m.rear_steer_rate = meas.rear_steer_angle, meas.rear_steer_rate
    _fill_wheels(m.wheel_speed, meas.wheel_speed)
    _fill_wheels(m.applied_torque, truth.applied_torque if meas.applied_torque is None
                 else meas.applied_torque)
    return m


def fill_sample(msgs: dict[str, Any], out: StepOutputs, stamp: Any) -> dict[str, Any]:
    """Fill every message of ``msgs`` (topic -> message; any subset of SAMPLE_TOPICS) with
    sample ``out`` stamped ``stamp`` (the clock message gets it as its time)."""
    meas, truth = out.measurement, out.truth
    for topic, m in msgs.items():
        if topic == topics.CLOCK:
            m.clock = stamp
            continue
        m.header.stamp = stamp
        if topic == topics.IMU:
            fill_imu(m, meas)
        elif topic == topics.SENSED_ODOM:
            fill_sensed_odometry(m, meas)
        elif topic == topics.ACTUATOR_STATE:
            fill_actuator_state(m, meas, truth)
        elif topic == topics.GROUND_TRUTH_PATH_MEASUREMENT:
            fill_path_measurement(m, out.true, truth.vx, out.reference_speed)
        elif topic == topics.GROUND_TRUTH_ODOM:
            fill_odometry(m, truth.x, truth.y, truth.heading, truth.vx, truth.vy, truth.yaw_rate)
        else:
            raise ValueError(f"the simulator publishes no sample on {topic}")
    return msgs


def command_values(topic: str, msg: Any) -> tuple[float, ...]:
    """The numbers of a command the plant would take (checked for finiteness first); a
    controller's command topic or the vehicle's."""
    name = _NAMES.get(topic)
    if name == "front_steer":
        return (msg.angle,)
    if name == "rear_steer":
        return (msg.reference_angle, msg.actuator_torque)
    if name == "wheel_torques":
        t = msg.torque
        return (t.front_left, t.front_right, t.rear_left, t.rear_right)
    raise ValueError(f"{topic} is not a command topic; commands: {', '.join(_NAMES)}")


def apply_command(inputs: PlantInputs, topic: str, msg: Any) -> bool:
    """Set the plant inputs a command message carries; False (nothing set: the last valid
    command is held) when a value is NaN/inf. A rear command sets angle or torque mode."""
    values = command_values(topic, msg)
    if not all(map(math.isfinite, values)):
        return False
    name = _NAMES[topic]
    if name == "front_steer":
        inputs.front_steer = float(msg.angle)
    elif name == "rear_steer":
        torque_mode = bool(msg.active and msg.control_mode == REAR_TORQUE_MODE)
        inputs.rear_torque_mode = torque_mode
        inputs.rear_steer = float(msg.reference_angle) if msg.active else 0.0
        inputs.rear_steer_torque = float(msg.actuator_torque) if torque_mode else 0.0
    else:
        import numpy as np
        inputs.wheel_torque = np.array(values, dtype=float)
    return True
