# Nominal front-steering controller node of seed 001 (ftc_controller/front_nominal_node.py,
# docs/equations.md 2.7) with the baseline speed-keeping torques (docs/equations.md 1.8). Defaults equal
# FrontNominalParams (a test checks it); front_nominal.py says why k0, k1, yaw_rate_gain differ
# from the 2.4 proposal.
front_nominal_controller:
  ros__parameters:
    vehicle: chen2019             # vehicle parameter file of ftc_common/config (or a YAML path)
    period: 0.01                  # [s] control period (scripts/ftc run sets the scenario's)
    k0: 16.0                      # [1/s^2] K0 of eq 24
    k1: 8.0                       # [1/s]   K1 of eq 24
    yaw_rate_gain: 0.5            # [s] model-matching yaw-rate loop; 0 = the bare 2.7 law
    heading_form: atan2           # atan2 (eq 26 fix) | arctan (eq 26 as printed)
    steer_limit: 0.5              # [rad] |d_f_des|
    k_v: 1.0                      # [1/s] speed-keeping gain (torques)
