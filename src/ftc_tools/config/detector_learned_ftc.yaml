# The learned detector acting in the loop (issue 14 item 3): detector.yaml's drives, faults and
# sensor realism with learned_ftc (`scripts/ftc campaign --campaign detector_learned_ftc`): the
# `online` row of the summary scores the shipped model as it ran in each drive (its alarm,
# which switched in rear steering); the residual, g_hat and tree rows are trained and scored
# on these drives as on any campaign. Use another --seed than the model's training campaign
# (14) for drives the model has never seen.
configuration: learned_ftc      # the shipped learned detector acting
fault_free_fraction: 0.3        # more healthy drives: false alarms are what the threshold buys
train_fraction: 0.5
onset_s: [3.0, 12.0]
min_fault_s: 2.0
scenarios:
  - chen2019_case1_lane_change_nofault
  - steady_state_circle
  - haddad2014_double_lane_change_nofault
  - chen2019_case2_circle_nofault
  - iso3888_1_double_lane_change_nofault        # 0.7 g at its speed on mu 1
  - iso3888_1_double_lane_change_80kmh_nofault  # the standard's 80 km/h: at the grip limit
  - iso3888_2_obstacle_avoidance_nofault
sensor_draws:
  noise_scale: [1.0, 3.5]       # x every *_noise_std below, uniform per run
  yaw_rate_bias: [-0.0087, 0.0087]  # [rad/s] +-0.5 deg/s, uniform per run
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
  front_steer_efficiency:       # servo tracks magnitude * command (seed 001: 0.5); 0.7 hid
    weight: 1.0                 # below 3 noise sigma on gentle drives (30 % of these faults
    targets: [front_steer]      # never observable): 0.2-0.6 keeps the faulty runs that never
    magnitude: [0.2, 0.6]       # become observable under 10 %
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
    max_depth: 8                  # 6 -> 8 with the residual means, gains and z features
    min_samples_leaf: 100         # of issue 14: 82 % of the observable faults at 0 false
                                  # alarms (depth 6 / leaf 40: 80 %; 8 / 40: 85 % at 0.5 %)
    probability_threshold: calibrate  # P(faulty): the lowest value at which no healthy
                                      # training frame sequence alarms (unweighted leaves mix
                                      # classes; 0.5 alarms on most healthy runs)
    debounce_frames: 3             # frames in a row (0.1 s of evidence at 20 Hz): 2 let one
                                   # run in 70 of the 3x-noise sweep alarm on a noise burst
