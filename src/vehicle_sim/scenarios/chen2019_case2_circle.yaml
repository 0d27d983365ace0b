# Seed 000 (Chen et al. 2019), case study 2 (paper section 4.2): quarter circle of radius 100 m
# turning right, then a tangent straight line, with a sinusoidal "dynamic input" fault.
# docs/equations.md 1.10 (case 2), 1.11 (defaults), 4.1 item 14 (the sine fault is unspecified).
# Tags as in docs/equations.md: [paper] = given by the paper, [proposed] = our choice (reason given).
name: chen2019_case2_circle
description: >-
  Quarter circle R = 100 m to the right, then a tangent line; mu 0.8, 20 m/s; sine yaw-moment
  disturbance 2000 N m at 0.5 Hz from t = 2 s (seed 000 case 2).
reference: >-
  Chen et al., Adv. Eng. Software 134 (2019) 22-30, section 4.2 (case 2, Figs 8-11);
  docs/equations.md 1.10, 4.1 item 14
vehicle:
  name: chen2019            # seed 000 Table 1 + docs/equations.md 1.11 defaults
  overrides: {}
mu: 0.8                     # [paper]
speed: 20.0                 # [m/s] [paper]
lane_width_m: 3.5           # [proposed] not given; docs/equations.md 2.2 standard lane
path:
  type: circle_then_line
  params:
    radius_m: 100.0         # [paper] quarter circle R = 100 m, rho = -0.01 1/m (right turn)
    direction: right        # [paper]
    arc_angle_deg: 90.0     # [paper] arc 157.1 m = 7.85 s at 20 m/s
    line_m: 200.0           # [paper] tangent line; [proposed] length: path 357 m >= 12 s * 20 m/s
    lead_in_m: 0.0          # [proposed] 1.10: start on the arc with zero errors
duration_s: 12.0            # [proposed] arc (7.85 s) + 4 s on the line
control_period_s: 0.01      # [proposed] 10 ms lockstep period (docs/architecture.md)
plant_dt_s: 0.001           # [proposed] docs/equations.md 1.11: dt = 1 ms
seed: 0
sensors: {}                 # vehicle_sim.sensors.SensorConfig defaults
faults:
  - kind: dynamic_input     # [paper] "a sine wave" acting on the whole vehicle (g(t) of eq 11)
    target: body
    magnitude: 2000.0       # [proposed] 1.10: A_g = 2 rad/s^2 of yaw acceleration = 2000 N m with Iz = 1000
    frequency_hz: 0.5       # [proposed] 1.10: f_g = 0.5 Hz
    onset_s: 2.0            # [proposed] 1.10: t_g = 2 s (on the arc)
controller:
  config: passive_ftc       # seed 000: SMO + TDE + SMC + orientated tyre-force allocation
  params: {}
initial:                    # [proposed] 1.10: start on the arc with zero errors
  lateral_offset_m: 0.0
  heading_error_rad: 0.0
