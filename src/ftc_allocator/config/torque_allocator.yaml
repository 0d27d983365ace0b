# Torque allocator node (ftc_allocator/allocator_node.py): orientated tyre-force allocation of
# seed 000 (eqs 23-32, docs/equations.md 1.8) with the speed-keeping force row. Defaults equal
# AllocatorParams (a test checks it); reasons for [proposed] values are in allocation.py.
torque_allocator:
  ros__parameters:
    vehicle: chen2019             # vehicle parameter file of ftc_common/config (or a YAML path)
    period: 0.01                  # [s] control period (scripts/ftc run sets the scenario's)
    mu_road: 0.8                  # [-] |Fx_i| <= mu_road*Fz_i (scripts/ftc run: scenario mu)
    kf_mode: adaptive             # adaptive (eq 32') | fixed ("without FTC": kf_fixed)
    kf0: 0.005                    # [rad * rad/s^2] eq 32' numerator
    kf_min: 0.05                  # [-] eq 32' clamp
    kf_max: 0.95                  # [-] eq 32' clamp
    kf_fixed: 0.5                 # [-] kf of kf_mode fixed
    bx_convention: physical       # physical (eq 3') | paper_literal (eq 3 as printed)
    speed_keeping: augmented      # augmented (total-force row) | none (eq 27 only) | load_proportional
    k_v: 1.0                      # [1/s] speed P gain
    k_i: 0.2                      # [1/s^2] speed I gain; 0 = P law as printed
    integral_force_max: 6500.0    # [N] clamp of the speed integral force
    f_r: 0.015                    # [-] rolling-resistance feed-forward
    force_row_weight: 100.0       # [-] Q = q_M*diag(force_row_weight*b_s^2, 1)
    moment_row_weight: 100.0      # [1/m^2] q_M; 1 = eq 23 as printed
    torque_limit: 400.0           # [N m] per in-wheel motor
    fz_min_fraction: 0.05         # [-] Fz_i >= this*m*g/4 (wheel lift)
    passes: 3                     # [-] saturate / re-solve passes
    use_isolation: false          # read MonitorStatus (previous period): an isolated failed motor gets 0 N m
