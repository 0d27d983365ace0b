# State observer node (ftc_observer/observer_node.py): the sliding-mode observer of seed 000
# (eqs 12-15, docs/equations.md 1.5) or the Luenberger baseline of seed 002 (docs/equations.md 3.2).
# Defaults equal SmoParams / LuenbergerParams (a test checks it); 3-vectors are in the channel
# order [yaw rate rad/s, heading error rad, lateral offset m].
observer:
  ros__parameters:
    vehicle: chen2019             # vehicle parameter file of ftc_common/config (or a YAML path)
    period: 0.01                  # [s] control period (scripts/ftc run sets the scenario's)
    estimator: smo                # smo | luenberger
    poles: [-10.0, -12.0, -14.0, -16.0]   # [rad/s] eig(A - H C) (1.11); Luenberger: continuous poles
    xi1: [0.01, 0.005, 0.05]      # boundary layer, ~3x sensor noise (1.11)
    xi0: [0.005, 0.0025, 0.025]   # adaptation threshold, 0 < xi0 <= xi1 (1.11: xi1/2)
    mu0: [1.0, 0.05, 0.2]         # initial switching gains (1.11)
    mu_min: [0.1, 0.005, 0.02]    # lower clamp, 0.1*mu0 (1.11)
    k_bar: [200.0, 5.0, 20.0]     # [1/s^2] adaptation gains, K_i = k_bar_i*dt_sub (1.11)
    max_substep: 0.001            # [s] Euler substep of the 10 ms period (1.11 assumes dt = 1 ms)
    switching: componentwise      # componentwise (Issue C fix) | vector_norm (eq 13 literal)
    injection_map: steering_matched   # steering_matched (1.5 Issue A option) | output (Gamma = C')
    mu_law: plestan               # plestan (eq 15') | product_crossing (eq 15 literal)
    measurement_hold: foh         # foh | zoh: measurement between samples
    luenberger_form: current      # current | predictor (seed 002 eq 5 as printed)
