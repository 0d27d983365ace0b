# FAULT-FREE VARIANT of iso3888_1_double_lane_change.yaml: identical except name, description and
# faults (none). It is the nominal reference the faulty run is compared with.
# ISO 3888-1:2018 double lane change (severe lane change) on its gentlest drivable line, at the
# speed where that line needs 0.7*mu*g on mu = 1, with a drop of efficiency of the front steering
# actuator as the car enters the first gate. docs/equations.md 2.8 (ISO 3888-1 paragraph).
# Tags as in docs/equations.md: [standard] = ISO 3888-1:2018, [proposed] = our choice (reason given).
name: iso3888_1_double_lane_change_nofault
description: >-
  Fault-free variant of iso3888_1_double_lane_change: ISO 3888-1 double lane change on the
  gentlest line aligned in the cone lanes, 18.5 m/s (0.69 g on mu 1); no fault.
reference: >-
  ISO 3888-1:2018 (track: section lengths 15/30/25/25/15/15 m, widths 1.1w/1.2w/1.3w + 0.25 m,
  offset 3.5 m); docs/equations.md 2.8 (ISO 3888-1 paragraph), 2.2
vehicle:
  name: chen2019            # [proposed] the plant every shipped scenario uses (width 1.7 m)
  overrides: {}
mu: 1.0                     # [proposed] dry road, mu = 1 (the 0.7 g speed is for mu = 1)
speed: 18.5                 # [m/s] [proposed] v = sqrt(0.7*9.81/0.019794) = 18.63 m/s, rounded down
lane_width_m: 3.5           # [proposed] 2.2: road lane before and after the gates (|e| rule there)
path:
  type: iso3888_double_lane_change
  params:
    vehicle_width_m: 1.7    # [standard] cone lanes from the vehicle width (chen2019: 1.7 m)
    lane_offset_m: 3.5      # [standard]
    direction: left         # [standard] the side lane is on the left
    line: drivable          # [proposed] 2.8: the gentlest line aligned in the cone lanes
    ramp_fraction: 0.25     # [proposed] 2.8: curvature ramps at half the front servo's rate limit
    lead_in_m: 37.0         # [proposed] 2.0 s at 18.5 m/s before the first gate
    lead_out_m: 65.0        # [proposed] path 227.5 m >= 12 s * 18.5 m/s = 222 m
duration_s: 12.0            # [proposed] the exit lane ends at x = 162 m (t = 8.8 s); 3.2 s lead-out
control_period_s: 0.01      # [proposed] 10 ms lockstep period (docs/architecture.md)
plant_dt_s: 0.001           # [proposed] 1 ms plant step
seed: 0
sensors: {}                 # vehicle_sim.sensors.SensorConfig defaults
faults: []                  # none (see iso3888_1_double_lane_change.yaml for the fault)
controller:
  config: combined_ftc      # [proposed] 2.8: the one that keeps the car in the cone lanes at 0.69 g, fault or not
  params: {}
initial:                    # start at s = 0 on the path
  lateral_offset_m: 0.0
  heading_error_rad: 0.0
