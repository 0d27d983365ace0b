# Residual-threshold fault monitor (docs/equations.md 2.2; seed 001).
std_msgs/Header header      # stamp: time of the residual sample evaluated
uint8 NOMINAL=0             # no alarm: front steering only
uint8 REAR_STEER_ACTIVE=1   # alarm latched: rear steering switched in
uint8 mode                  # NOMINAL or REAR_STEER_ACTIVE
float64 residual            # r = Y_ref - Y (or minus the lateral offset on curved paths) [m], left positive
float64 threshold           # r_th [m]: |r| > r_th for the debounce count trips the alarm
float64 fault_estimate_residual   # ||g_hat|| when the second residual is enabled, else 0 [mixed units]
float64 fault_estimate_threshold  # its threshold, 0 when disabled
bool alarm                  # latched alarm flag (true once tripped)
builtin_interfaces/Time alarm_time  # when the alarm tripped (zero while none)
