# Time-delay estimate of the lumped dynamic fault input g(t) of eq 11 (docs/equations.md 1.6, eq 16).
# It is the disturbance level in the model's state equation, not the physical fault size.
std_msgs/Header header      # stamp: time of the state estimate it was computed from

# g_hat = [beta channel rad/s, yaw-rate channel rad/s^2, heading-error channel rad/s,
#          lateral-offset channel m/s]; same units as x_dot of eq 11. Positive in the sense of
#          the state it drives (e.g. g_hat[1] > 0 pushes the yaw rate CCW).
float64[4] g_hat
float64 g_hat_norm          # ||g_hat|| (Euclidean, mixed units as in the paper)
float64 g1_hat_norm         # ||g1_hat||, the first two entries: the SMC gain tau = ||g1_hat|| + epsilon (eq 21)
