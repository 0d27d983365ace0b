# Upper-layer sliding-mode control output (docs/equations.md 1.7, eqs 17-22): u = [delta_f, DeltaMz].
std_msgs/Header header      # stamp: the measurement it was computed from; frame_id: base_link
float64 front_steer         # delta_f command [rad]: front road-wheel angle, left (CCW) positive
float64 yaw_moment          # DeltaMz [N m]: external yaw moment demanded from the motors, CCW positive
float64[2] sliding_surface  # s = [s1 rad, s2 rad/s] of eq 18 (x1 - x1r) + k (x2 - x2r)
float64 switching_gain      # tau = ||g1_hat|| + epsilon of eq 21 [rad/s^2-ish, mixed units as printed]
float64 reference_yaw_rate  # gamma_d [rad/s]: yaw-rate reference, CCW positive
bool saturated              # true when a command limit (angle or moment) clipped this output
