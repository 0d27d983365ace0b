# Seed 001 (Haddad, Aitouche, Cocquempot 2014), section 4: double lane change at 60 km/h on dry
# asphalt with a drop of efficiency of the front steering actuator at t = 3.6 s.
# docs/equations.md 2.8 (scenario and proposals), 2.2 (detection threshold, lane width), 4.2 item 11.
# Tags as in docs/equations.md: [paper] = given by the paper, [proposed] = our choice (reason given).
name: haddad2014_double_lane_change
description: >-
  Smooth (Falcone tanh) double lane change at 60 km/h, mu 1.2; front steering efficiency
  drops to 0.5 at t = 3.6 s; rear steering is the active FTC (seed 001).
reference: >-
  Haddad, Aitouche, Cocquempot, IFAC World Congress 2014, section 4 (Fig 3);
  docs/equations.md 2.8, 2.2
vehicle:
  name: chen2019            # [proposed] 2.8: reuse seed 000 Table 1 so both papers share one plant
  overrides: {}
mu: 1.2                     # [paper] dry asphalt, mu_max = 1.2
speed: 16.666667            # [m/s] [paper] 60 km/h
lane_width_m: 3.5           # [proposed] 2.2: W_lane = 3.5 m (security margins from the road width)
path:
  type: smooth_double_lane_change   # [proposed] 2.8: Falcone et al. 2007 analytic DLC (not given by the paper)
  params:
    x_end_m: 250.0          # [proposed] manoeuvre done by X ~ 100 m; path 250.8 m >= 14 s * 16.67 m/s
duration_s: 14.0            # [paper] Fig 3 time axis 0..14 s
control_period_s: 0.01      # [proposed] 10 ms lockstep period (docs/architecture.md)
plant_dt_s: 0.001           # [proposed] 1 ms plant step
seed: 0
sensors: {}                 # vehicle_sim.sensors.SensorConfig defaults
faults:
  - kind: front_steer_efficiency   # [paper] drop of efficiency of the front steering actuator
    target: front_steer
    magnitude: 0.5          # [proposed] 2.8: the servo tracks 0.5 * commanded angle (no magnitude in the paper)
    onset_s: 3.6            # [paper]
controller:
  config: active_ftc        # seed 001: residual detection + flatness/backstepping rear steering
  params: {}
initial:                    # [proposed] 2.8: start at X = 0 on the path
  lateral_offset_m: 0.0
  heading_error_rad: 0.0
