# Rear-axle steering command (docs/equations.md 2.4-2.6: flatness reference + backstepping torque).
std_msgs/Header header      # stamp: the measurement it was computed from (lockstep key)
uint8 ANGLE=0               # the actuator tracks reference_angle (position servo)
uint8 TORQUE=1              # the actuator is driven by actuator_torque U_r (seed 001 eq 39)
uint8 control_mode          # ANGLE or TORQUE
bool active                 # false: rear steering idle (held at 0 rad), as before a fault alarm
float64 reference_angle     # d_r_ref [rad]: rear road-wheel angle reference, left (CCW) positive (ISO)
float64 reference_rate      # d_r_ref_dot [rad/s]
float64 actuator_torque     # U_r [N m] about the rear steering axis, positive turns the wheels left
