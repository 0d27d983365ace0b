# Path-following measurement: the path tracker's (localisation pose projected onto the path
# rebuilt from /reference/path; docs/equations.md 1.3, eqs 8-10, and 1.12), and the simulator's
# ground truth (true pose, exact path). Path frame: tangent along travel, normal to the left.
std_msgs/Header header      # stamp: sample time; frame_id: map
float64 lateral_offset      # e [m]: CG distance from the path, positive when the CG is left of the path
float64 heading_error       # psi = psi_h - psi_d [rad], wrapped to (-pi, pi]; positive when pointing left of the tangent
float64 curvature           # rho [1/m] of the path at the projection point, positive for a left turn
float64 arc_length          # s [m]: distance along the path of the projection point
float64 longitudinal_speed  # vx [m/s], forward positive: the tracker's is the odometry's ground speed |v|, the ground truth's the body-x velocity
float64 reference_speed     # speed target [m/s] (the path tracker's parameter: the scenario's speed)
float64 reference_x         # projection point on the path, map frame [m]
float64 reference_y         # [m]
float64 reference_heading   # path tangent angle psi_d [rad], CCW from map x
