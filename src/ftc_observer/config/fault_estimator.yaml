# Time-delay fault estimator node (ftc_observer/fault_estimator_node.py), seed 000 eq 16
# (docs/equations.md 1.6). Defaults equal TdeParams (a test checks it).
fault_estimator:
  ros__parameters:
    vehicle: chen2019             # vehicle parameter file of ftc_common/config (or a YAML path)
    period: 0.01                  # [s] control period (scripts/ftc run sets the scenario's)
    form: paper                   # paper (eq 16 as printed) | injection (1.6)
    lowpass_tau: 0.02             # [s] first-order low pass on g_hat (1.6); 0 = off
