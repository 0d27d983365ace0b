# FAULT-FREE VARIANT of chen2019_case1_lane_change.yaml: identical except name, description and
# faults (none). It is the nominal reference the faulty run is compared with.
# Seed 000 (Chen et al. 2019), case study 1 (paper section 4.1): lane change with a
# steering-system fault. docs/equations.md 1.10 (case 1), 1.11 (defaults), 4.1 item 13 (feasibility).
# Tags as in docs/equations.md: [paper] = given by the paper, [proposed] = our choice (reason given).
name: chen2019_case1_lane_change_nofault
description: >-
  Fault-free variant of chen2019_case1_lane_change: straight road, clothoid lane change
  of one 5 m lane, straight again; mu 0.5, 20 m/s; no fault.
reference: >-
  Chen et al., Adv. Eng. Software 134 (2019) 22-30, section 4.1 (case 1, Figs 4-7);
  docs/equations.md 1.10, 4.1 item 13
vehicle:
  name: chen2019            # seed 000 Table 1 + docs/equations.md 1.11 defaults
  overrides: {}
mu: 0.5                     # [paper] road adhesion coefficient throughout
speed: 20.0                 # [m/s] [paper]
lane_width_m: 5.0           # [paper] "the width of the lane is 5 m"
path:
  type: clothoid_lane_change
  params:
    start_x_m: 90.0         # [proposed] 1.10: starts at t = 4.5 s, so the 5 s fault hits mid-manoeuvre
    change_length_m: 80.0   # [proposed] 1.10: the paper's 20 m needs ay = 40 m/s^2 >> mu*g (set 20.0 for the literal case)
    shift_m: 5.0            # [paper] one lane to the left (lateral shift A = lane width)
    after_m: 250.0          # [proposed] straight after the change; path 420 m >= 20 s * 20 m/s
duration_s: 20.0            # [proposed] lane change 4.5-8.5 s, then 11.5 s to settle (Fig 6: "finally 0 deg")
control_period_s: 0.01      # [proposed] 10 ms lockstep period (docs/architecture.md)
plant_dt_s: 0.001           # [proposed] docs/equations.md 1.11: dt = 1 ms
seed: 0
sensors: {}                 # vehicle_sim.sensors.SensorConfig defaults
faults: []                  # none (see chen2019_case1_lane_change.yaml for the fault)
controller:
  config: passive_ftc       # seed 000: SMO + TDE + SMC + orientated tyre-force allocation
  params: {}
initial:                    # [paper] starts on the path
  lateral_offset_m: 0.0
  heading_error_rad: 0.0
