# Measured actuator state from the simulator (sensor values: noise and bias per the scenario).
std_msgs/Header header      # stamp: sample time; frame_id: base_link
float64 front_steer_angle   # d_f [rad]: front road-wheel angle, left (CCW) positive
float64 front_steer_rate    # d_f_dot [rad/s]
float64 rear_steer_angle    # d_r [rad]: rear road-wheel angle, left (CCW) positive
float64 rear_steer_rate     # d_r_dot [rad/s]
WheelValues wheel_speed     # omega_i [rad/s]: wheel spin rate, positive rolling forward
WheelValues applied_torque  # T_i [N m]: the motor's torque estimate (delivered torque after lag, limits and faults, as its inverter estimates it; the simulator adds its motor_torque sensor channel), driving positive
