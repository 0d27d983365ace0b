# Rear-steer controller node of seed 001 (ftc_controller/rear_steer_node.py): flatness-based
# reference (docs/equations.md 2.3-2.5) and backstepping actuator torque (2.6), idle (rear angle held
# at 0) until the fault monitor's mode is REAR_STEER_ACTIVE; the path it follows is /reference/path
# (rebuilt from its poses as the path tracker does). Defaults equal RearSteerParams
# (a test checks it); rear_steer.py says why yaw_rate_gain and reference_acceleration are added.
rear_steer_controller:
  ros__parameters:
    vehicle: chen2019             # vehicle parameter file of ftc_common/config (or a YAML path)
    period: 0.01                  # [s] control period (scripts/ftc run sets the scenario's)
    K0: 4.0                       # [1/s^2] outer loop, eq 19
    K1: 4.0                       # [1/s] outer loop, eq 21
    rear_law: corrected           # corrected (2.6 fix) | paper (eq 43)
    c1: 20.0                      # [1/s] corrected law: z1 gain
    K2: 1000.0                    # [m^2/(s^2 rad^2)] corrected law: weight of z1
    K3: 40.0                      # [1/s] corrected law: z2 gain
    K4: 2.5                       # [m^2/rad^2] corrected law: weight of z2
    filter_wn: 40.0               # [rad/s] command filter on d_r_des
    reference_rate_limit: 0.5     # [rad/s] on d_r_des at activation (bumpless start)
    actuation: torque             # torque (U_r, eq 39) | angle (servo)
    reference_acceleration: exact # exact | approx (2.4)
    frame_swap: true              # 2.5 frame swap near +-90 deg path heading (at the foot point)
    yaw_rate_gain: 0.5            # [s] yaw-rate model-matching term; 0 = eq 27 as printed
