# Simulator node defaults (vehicle_sim/simulator_node.py). The scenario holds the physics.
vehicle_sim:
  ros__parameters:
    scenario: chen2019_case1_lane_change   # shipped name (vehicle_sim/scenarios) or a YAML path
    mode: lockstep               # lockstep | realtime
    required_commands: [front_steer, wheel_torques]   # lockstep waits for these each period
    command_timeout_s: 5.0       # wall s to wait for a period's commands, then hold the last ones
    startup_subscribers: 0       # start once this many subscribers match /sensors/odom
    startup_timeout_s: 30.0      # wall s to wait for the graph at startup, then start anyway
    startup_nodes: ['']          # nodes whose match reports must cover the graph first ('' = none)
    realtime_rate: 1.0           # realtime mode: sim seconds per wall second
    realtime_warmup_periods: 10  # realtime mode: first periods in lockstep (first calls of the stages)
    tf_rate_hz: 20.0             # TF for viewers every 50 ms of sim time (0 = none)
