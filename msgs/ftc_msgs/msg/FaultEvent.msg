# A fault the simulator injects into the plant, published when it is scheduled, when it becomes
# active and when it ends (ground truth for evaluating detectors).
std_msgs/Header header      # stamp: time of this event
# applied = magnitude * commanded angle (seed 000 case 1: 2)
string FRONT_STEER_GAIN="front_steer_gain"
# servo tracks magnitude * command, 0..1 (seed 001: 0.5)
string FRONT_STEER_EFFICIENCY="front_steer_efficiency"
# steering held at its angle at onset (target: front_steer / rear_steer)
string STEER_STUCK="steer_stuck"
# applied = command + magnitude [rad]
string STEER_OFFSET="steer_offset"
# motor delivers magnitude * command, 0..1 (target: a wheel name)
string MOTOR_LOSS="motor_loss"
# motor delivers 0 N m (target: a wheel name)
string MOTOR_DEAD="motor_dead"
# additive yaw moment magnitude*sin(2 pi f (t - onset)) [N m] (seed 000 case 2)
string DYNAMIC_INPUT="dynamic_input"
string kind                 # one of the constants above
string target               # front_steer, rear_steer, front_left, front_right, rear_left, rear_right or body
float64 magnitude           # kind-dependent, see above
float64 frequency           # [Hz] for DYNAMIC_INPUT, else 0
builtin_interfaces/Time onset   # when the fault acts (sim time)
builtin_interfaces/Time end     # when it stops; zero = never
bool active                 # true while the fault acts on the plant
