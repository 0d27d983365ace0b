# Per-wheel in-wheel-motor command from the allocator (docs/equations.md 1.8, eqs 23-32).
# Torque and force act along each wheel's heading; forward (driving) positive.
std_msgs/Header header      # stamp: the measurement it was computed from (lockstep key)
WheelValues torque          # motor torque command T_i = r * Fx_i [N m], driving positive
WheelValues longitudinal_force  # allocated tyre force Fx_i [N], forward positive
WheelValues vertical_load   # Fz_i used for the weights (eq 29) [N], always >= 0
float64 kf                  # allocation weight kf in (0, 1) of eq 23 (eq 32 when adaptive) [-]
float64 yaw_moment_demand   # DeltaMz requested [N m], CCW positive
float64 yaw_moment_achieved # Bx * Fx* actually allocated [N m], CCW positive
float64 total_force_demand  # desired sum of longitudinal forces (speed keeping) [N], forward positive
bool saturated              # true when a motor or friction limit clipped any wheel
