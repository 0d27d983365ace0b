# Upper-layer sliding-mode controller node (ftc_controller/smc_node.py), seed 000 eqs 17-22
# (docs/equations.md 1.7). Defaults equal SmcParams (a test checks it); the reasons for values
# that differ from docs/equations.md 1.11 are in ftc_controller/smc.py.
smc_controller:
  ros__parameters:
    vehicle: chen2019             # vehicle parameter file of ftc_common/config (or a YAML path)
    period: 0.01                  # [s] control period (scripts/ftc run sets the scenario's)
    use_fault_estimate: true      # false: g_hat forced to 0, tau = epsilon ("without FTC", 1.10)
    mu_road: 1.0                  # [-] road friction for the gamma_d clamp (scripts/ftc run: scenario mu)
    wn: 4.0                       # [rad/s] path-error natural frequency on s = 0 (1.7: 2; smc.py says why)
    zeta: 0.9                     # [-] path-error damping on s = 0
    switching: vector_norm        # vector_norm (eq 21 as printed) | componentwise
    epsilon: 0.3                  # [mixed] tau = ||g1_hat|| + epsilon
    xi2: 0.03                     # [mixed] boundary layer on ||s||
    epsilon_componentwise: [0.05, 0.2]   # [rad/s, rad/s^2] componentwise option
    xi2_componentwise: [0.005, 0.02]     # [rad, rad/s] componentwise option
    layer_gain_max: 20.0          # [1/s] widen the layer beyond tau/xi2 = this (discrete stability at 10 ms)
    feedforward: fixed            # fixed (eq 20 with x1r_dot) | literal (eq 20 as printed)
    explicit_compensation: false  # 1.7 option: u1 also cancels g1_hat
    tde_error_bound: 0.0          # [mixed] tau = epsilon + this with explicit_compensation
    rho_filter_tau: 0.1           # [s] low pass of rho for gamma_d_dot
    friction_margin: 0.85         # [-] |gamma_d| <= margin*mu_road*g/vx
    steer_limit: 0.5              # [rad] |delta_f|
    yaw_moment_limit: 5000.0      # [N m] |DeltaMz|
