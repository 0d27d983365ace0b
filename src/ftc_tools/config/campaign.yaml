# Fault-detection campaign (issue 6, ftc_tools.campaign): what `scripts/ftc campaign` draws
# its runs from. Every run: one base scenario (its own faults removed), the sensor noise
# below, and either no fault (fault_free_fraction) or ONE fault of a kind drawn by weight, on a
# target drawn uniformly, magnitude uniform in its range (either sign where marked), onset
# uniform in onset_s and leaving at least min_fault_s of fault before the end. The fault then
# lasts to the end of the run. Draws are reproducible from the campaign seed and the run
# index alone (numpy default_rng([seed, index])), whatever the number of workers.
configuration: passive_ftc      # the loop every run drives: its SMO + time-delay estimator
                                # supply g_hat; no detector acts on the loop, so the three
                                # detectors are scored on the same runs
fault_free_fraction: 0.2        # share of runs without a fault (false-alarm statistics)
train_fraction: 0.5             # share of runs the decision tree is trained on; every
                                # detector is scored on the other (held-out) runs only
onset_s: [3.0, 12.0]            # [s] uniform fault onset (after the entry transients)
min_fault_s: 2.0                # [s] at least this much faulty driving in every faulty run
scenarios:                      # base scenarios, drawn with equal probability
  - chen2019_case1_lane_change_nofault   # 20 s, lane change at 20 m/s on mu 0.5
  - steady_state_circle                  # 20 s, R 50 m at 12 m/s on mu 1.0
  - haddad2014_double_lane_change_nofault  # 14 s, ISO double lane change at 60 km/h on mu 1.2
  - chen2019_case2_circle_nofault        # 12 s, arc + line at 20 m/s on mu 0.8
sensors:                        # vehicle_sim.sensors.SensorConfig: white noise on every run
  yaw_rate_noise_std: 0.002     # [rad/s] automotive MEMS gyro, 100 Hz
  accel_noise_std: 0.05         # [m/s^2]
  wheel_speed_noise_std: 0.05   # [rad/s]
  steer_angle_noise_std: 0.0005 # [rad]
  position_noise_std: 0.02      # [m] RTK GNSS
  heading_noise_std: 0.002      # [rad] dual-antenna GNSS / INS
  speed_noise_std: 0.02         # [m/s]
  course_noise_std: 0.002       # [rad]
  motor_torque_noise_std: 4.0   # [N m] inverter torque estimate from phase currents (~1 % of
                                # the 400 N m rating); the detectors read it, not the true torque
faults:                         # kind: weight, targets, magnitude range (vehicle_sim.faults)
  front_steer_gain:             # applied angle = magnitude * command
    weight: 1.0
    targets: [front_steer]
    magnitude: [1.3, 2.0]
  front_steer_efficiency:       # servo tracks magnitude * command (seed 001: 0.5)
    weight: 1.0
    targets: [front_steer]
    magnitude: [0.3, 0.7]
  steer_stuck:                  # front wheels held at their angle at onset
    weight: 1.0
    targets: [front_steer]
  steer_offset:                 # applied angle = command + magnitude [rad]
    weight: 1.0
    targets: [front_steer]
    magnitude: [0.01, 0.04]     # [rad] 0.6-2.3 deg
    either_sign: true
  motor_loss:                   # one motor delivers magnitude * its command
    weight: 1.0
    targets: [front_left, front_right, rear_left, rear_right]
    magnitude: [0.0, 0.5]
  motor_dead:                   # one motor delivers nothing
    weight: 1.0
    targets: [front_left, front_right, rear_left, rear_right]
  dynamic_input:                # additive sine yaw moment (seed 000 case 2)
    weight: 1.0
    targets: [body]
    magnitude: [1500.0, 5000.0] # [N m] amplitude
    either_sign: true
    frequency_hz: [0.2, 1.0]
detectors:
  arm_s: 1.0                    # [s] no detector judges the first second: the observer and
                                # the fault estimator start from zero and converge (healthy
                                # ||g_hat|| reaches 4.5 before 1 s, 2.6 after, seed-7 campaign)
  residual:                     # seed 001's monitor on |r| = |e| (fault_monitor defaults)
    threshold: 0.5              # [m] r_th (docs/equations.md 2.2 [proposed]); or 'calibrate'
    debounce: 3                 # control periods in a row
  g_hat:                        # seed 000's ||g_hat|| (configurations.COMBINED_G_HAT_THRESHOLD)
    threshold: 3.0              # or 'calibrate': the training runs' healthy maximum x (1 + margin)
    debounce: 3
  tree:                         # fault_monitor.tree_detector.TreeParams
    max_depth: 6
    min_samples_leaf: 40
    probability_threshold: calibrate  # P(faulty): the lowest value at which no healthy
                                      # training frame sequence alarms (unweighted leaves mix
                                      # classes; 0.5 alarms on most healthy runs)
    debounce_frames: 2
