# Command gate node (ftc_controller/command_gate_node.py): passes the controllers' commands to
# the vehicle, sends a safe command when one goes missing. Defaults equal GateParams (a test
# checks it); scripts/ftc run sets required_commands, period, vehicle and heartbeats per run.
command_gate:
  ros__parameters:
    vehicle: chen2019             # vehicle parameter file of ftc_common/config (motor torque limit)
    period: 0.01                  # [s] control period (scripts/ftc run sets the scenario's)
    required_commands: [front_steer, wheel_torques]   # commands that must come every period
    heartbeats: ""                # "node=topic,...": a node is silent while its topic is (one output each)
    missing_periods: 3            # periods a required command may be missing before the safe command
    recover_periods: 10           # on-time periods after which the controllers' commands pass again
    brake_torque_nm: -150.0       # [N m] per wheel, the safe command's braking torque
    brake_ramp_nm_s: 600.0        # [N m/s] torque ramp of the safe command
    stop_speed_m_s: 0.5           # [m/s] below this the safe torque ramps to 0 (no reversing)
