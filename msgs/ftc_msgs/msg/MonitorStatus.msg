# Fault monitor status: the residual-threshold monitor (docs/equations.md 2.2; seed 001) or the
# learned detector (docs/equations.md 3.5); both latch the alarm that switches in rear steering.
std_msgs/Header header      # stamp: time of the residual sample evaluated
uint8 NOMINAL=0             # no alarm: front steering only
uint8 REAR_STEER_ACTIVE=1   # alarm latched: rear steering switched in
uint8 mode                  # NOMINAL or REAR_STEER_ACTIVE
uint8 RESIDUAL=0            # detector: the residual-threshold monitor (fault_monitor node)
uint8 LEARNED=1             # detector: the learned decision tree (learned_monitor node)
uint8 detector              # which detector publishes this status
float64 residual            # r = Y_ref - Y (or minus the lateral offset on curved paths) [m], left positive
float64 threshold           # r_th [m]: |r| > r_th for the debounce count trips the alarm (0: learned)
float64 fault_estimate_residual   # ||g_hat|| when the second residual is enabled, else 0 [mixed units]
float64 fault_estimate_threshold  # its threshold, 0 when disabled
float64 fault_probability         # learned: P(faulty) of the newest judged 20 Hz frame [-] (0 before any)
float64 probability_threshold     # learned: a frame is faulty when P(faulty) exceeds it [-] (0: residual)
bool alarm                  # latched alarm flag (true once tripped)
builtin_interfaces/Time alarm_time  # when the alarm tripped (zero while none)
# Fault isolation (learned detector with an isolation tree, docs/equations.md 3.7): empty
# strings until decided (a fixed number of frames after the alarm), then latched.
string failed_actuator      # front_steer, rear_steer, front_left, front_right, rear_left, rear_right, or body (external disturbance)
string fault_kind           # the FaultEvent kind it most resembles (e.g. motor_dead, front_steer_gain, dynamic_input)
float64 isolation_confidence  # the failed actuator's share of the summed class probability [0..1] (0 until decided)
