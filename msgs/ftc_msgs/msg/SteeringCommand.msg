# Road-wheel steering angle command for one axle's steering servo (angle-controlled).
std_msgs/Header header      # stamp: the measurement it was computed from (lockstep key)
float64 angle               # commanded road-wheel angle [rad], left (CCW) positive (ISO)
