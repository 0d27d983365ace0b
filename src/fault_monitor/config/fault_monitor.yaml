# Residual-threshold fault monitor node (fault_monitor/monitor_node.py), seed 001 / docs/equations.md
# 2.2. Defaults equal MonitorParams (a test checks it).
fault_monitor:
  ros__parameters:
    period: 0.01                  # [s] control period (scripts/ftc run sets the scenario's)
    threshold_m: 0.5              # [m] r_th on the lateral residual (2.2 proposed)
    debounce_samples: 3           # [-] consecutive samples over r_th to trip (2.2 proposed)
    fault_estimate_threshold: 0.0 # ||g_hat|| threshold of the second residual; 0 = off
    fault_estimate_debounce: 3    # [-] consecutive samples over it
    lane_width_m: 3.5             # [m] W_lane for the road-exit report (scripts/ftc run: scenario)
    vehicle_width_m: 1.7          # [m] W_veh
    arm_s: 1.0                    # [s] no sample before it is judged (observer/estimator converging)
