# Learned fault detector node (fault_monitor/learned_monitor_node.py), docs/equations.md 3.6.
# Defaults equal LearnedMonitorParams (a test checks it).
learned_monitor:
  ros__parameters:
    vehicle: chen2019             # vehicle parameter file (scripts/ftc run sets the scenario's)
    period: 0.01                  # [s] control period (scripts/ftc run sets the scenario's)
    model_file: ''                # detector model (JSON); '' = the shipped detector_tree.json
    arm_s: -1.0                   # [s] frames before it are not judged; < 0: the model's own
    actuator_model_dt: 0.001      # [s] step of the healthy actuator model (scripts/ftc run sets the plant's)
