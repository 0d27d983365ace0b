# Steady-state circular driving in the linear tyre range, no fault: a sanity and calibration
# run (yaw rate -> vx/R, gamma_d = vx*rho of docs/equations.md 1.7, understeer of 1.2), not a paper
# result. Every value here is [proposed].
name: steady_state_circle
description: >-
  Constant-radius circle R = 50 m to the left at 12 m/s (ay = 2.9 m/s^2, 0.3 g: linear
  tyres), mu 1.0, no fault; nominal controller.
reference: >-
  No paper figure; checks the steady state gamma = vx*rho (docs/equations.md 1.3, 1.7) and the
  single-track model of 1.2 in its linear range
vehicle:
  name: chen2019
  overrides: {}
mu: 1.0                     # dry road: ay / (mu*g) = 0.29, far from saturation
speed: 12.0                 # [m/s] ay = vx^2/R = 2.88 m/s^2; front slip angle ~1.2 deg
lane_width_m: 3.5
path:
  type: circle
  params:
    radius_m: 50.0
    direction: left
    turns: 1.0              # path 314 m >= 20 s * 12 m/s
duration_s: 20.0            # entry transient settles in a few seconds; ~15 s of steady state
control_period_s: 0.01
plant_dt_s: 0.001
seed: 0
sensors: {}
faults: []
controller:
  config: nominal
  params: {}
initial:
  lateral_offset_m: 0.0
  heading_error_rad: 0.0
