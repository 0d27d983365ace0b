# Output of a state observer for the path-following model x = [beta, gamma, psi, e]
# (docs/equations.md 1.4, eq 11). ISO frames: body x forward, y left, z up; yaw CCW positive.
std_msgs/Header header      # stamp: time of the measurement this estimate is for; frame_id: base_link

uint8 SMO=0                 # sliding-mode observer, seed 000 eqs 12-15
uint8 LUENBERGER=1          # Luenberger baseline, seed 002 eqs 5-6 (docs/equations.md 3.2)
uint8 estimator             # which observer produced this (SMO or LUENBERGER)

float64 sideslip            # beta_hat [rad]: CG sideslip, atan(vy/vx); positive when the velocity points left of body x
float64 yaw_rate            # gamma_hat [rad/s]: body yaw rate, CCW (left turn) positive
float64 heading_error       # psi_hat [rad]: vehicle heading minus path tangent; positive when pointing left of the path
float64 lateral_offset      # e_hat [m]: CG distance from the path, positive when the CG is left of the path
float64 longitudinal_speed  # vx [m/s]: the measured forward speed the design model was evaluated at

# e_y = y_hat - y, the observer output error [yaw rate rad/s, heading error rad, lateral offset m]
float64[3] output_error
# mu = [mu1, mu2, mu3]: adaptive switching gains of eq 15 for the same three channels
# [rad/s^2, rad/s, m/s] (units of the channel per second); all zero for LUENBERGER
float64[3] switching_gain
# Mean output-injection rate over the last period, H*(y - y_hat) + Gamma*lambda_y
# [rad/s, rad/s^2, rad/s, m/s]: the "injection" form of the fault estimate (docs/equations.md 1.6)
float64[4] injection
