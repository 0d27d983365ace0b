# Vehicle of Chen et al. 2019 (seed 000, Table 1) on the 4WS4WD plant, SI units, angles in rad.
# Flat mapping field -> value, read by ftc_common.vehicle.load_vehicle_params("chen2019").
# Every field of VehicleParams must appear once; ranges are in the field metadata.
# Sources: "T1" = seed 000 Table 1 (docs/equations.md 1.1); "EQ x.y" = proposed in docs/equations.md
# section x.y; "here" = proposed for the plant in ftc_common/vehicle.py (reasons there).
m: 800.0                        # [kg] vehicle mass; T1
Iz: 1000.0                      # [kg m^2] yaw moment of inertia; T1
lf: 0.795                       # [m] CG to front axle; T1
lr: 0.975                       # [m] CG to rear axle; T1
bf: 0.775                       # [m] front half tread; T1
br: 0.775                       # [m] rear half tread; T1
r: 0.245                        # [m] effective wheel radius; T1
Cf: 60000.0                     # [N/rad] front cornering stiffness (axle, tyre_factor 1); T1
Cr: 40000.0                     # [N/rad] rear cornering stiffness (axle, tyre_factor 1); T1
tyre_factor: 1.0                # [-] axle stiffness = tyre_factor * Cf (1 or 2); EQ 1.2
h: 0.50                         # [m] CG height; EQ 1.11
J_w: 1.0                        # [kg m^2] wheel + in-wheel motor spin inertia; EQ 2.8
f_i: 0.2                        # [N m s/rad] wheel viscous friction; EQ 2.8
J_f: 1.0                        # [kg m^2] front steering inertia (road-wheel level); EQ 2.8
J_r: 1.0                        # [kg m^2] rear steering inertia (road-wheel level); EQ 2.8
B_f: 20.0                       # [N m s/rad] front steering damping; EQ 2.8
B_r: 20.0                       # [N m s/rad] rear steering damping; EQ 2.8
steer_torque_max: 500.0         # [N m] steering actuator torque limit |U_f|, |U_r|; EQ 2.8
motor_torque_max: 400.0         # [N m] in-wheel motor torque limit; EQ 1.8
f_r: 0.015                      # [-] rolling-resistance coefficient; EQ 1.8
width: 1.7                      # [m] vehicle width; EQ 2.2
rear_steer_max: 0.1745          # [rad] rear road-wheel angle hard stop (10 deg); EQ 2.4
rear_steer_rate_max: 0.5        # [rad/s] rear angle-servo rate limit; EQ 2.4
motor_tau: 0.02                 # [s] motor torque first-order lag; here
front_steer_max: 0.6            # [rad] front road-wheel angle hard stop (34 deg); here
front_steer_tau: 0.03           # [s] front angle-servo lag; here
front_steer_rate_max: 1.0       # [rad/s] front angle-servo rate limit; here
rear_steer_tau: 0.03            # [s] rear angle-servo lag; here
steer_velocity_tau: 0.005       # [s] servo inner velocity-loop lag; here
rear_aligning_stiffness: 0.0    # [N m/rad] M_Tr = k_sa*d_r, rear torque mode (0 = off); EQ 2.1
long_slip_stiffness: 20.0       # [N/N per unit slip] longitudinal stiffness C_kappa/Fz; here
cornering_load_exponent: 0.8    # [-] C_alpha ~ (Fz/Fz0)^n; here
slip_speed_eps: 2.0             # [m/s] slip denominators max(|v_wheel|, eps); here
load_transfer_tau: 0.05         # [s] lag of ax, ay feeding the eq 29 load transfer; here
