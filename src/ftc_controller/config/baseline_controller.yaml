# Baseline path follower (no fault tolerance): LQR on the lateral error model (Rajamani 2012,
# sec. 3.2-3.3) + curvature feed-forward, and the speed-keeping force law of docs/equations.md 1.8.
# J = integral(x' Q x + R(vx) delta^2) dt, x = [e, e_dot, psi, psi_dot], Q = diag(q_e, 0, q_psi,
# q_psi_dot), R(vx) = r_delta * (vx / 20 m/s)^2: R grows with vx^2 so the heading loop stays
# below the steering servo's bandwidth (damping >= 0.49 over 5-35 m/s with the servo modelled).
baseline_controller:
  ros__parameters:
    vehicle: chen2019        # vehicle parameter file of ftc_common/config (or a YAML path)
    q_e: 1.0                 # [1/m^2]      Bryson: 1 m
    q_psi: 30.0              # [1/rad^2]    Bryson: 0.18 rad (10 deg)
    q_psi_dot: 1.0           # [s^2/rad^2]  Bryson: 1 rad/s
    r_delta: 100.0           # [1/rad^2]    Bryson: 0.1 rad at 20 m/s
    steer_limit: 0.5         # |front steer command| limit [rad]
    k_v: 1.0                 # speed-keeping gain [1/s]
