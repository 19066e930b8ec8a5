# Default Amphib scenario: drive from flat land down a 15 deg bank ramp into the water.
# Flat approach (sandy loam), ramp crest at odom X = 30 m, waterline 12 m down the slope,
# wet bank soil over the last 2 m above the waterline (params.py defaults), calm water.
# The driver: first gear, part throttle on land; from the crest off the throttle and on
# the brakes (engine braking alone does not hold 25 t on 15 deg), rolling down at about
# 2 m/s; throttle again at the water's edge (tracks + water jets, mode auto), full
# throttle afloat.
name: ramp_entry
duration_s: 60.0
seed: 0
soil: sandy_loam
initial: {x_m: 0.0, y_m: 0.0, yaw_rad: 0.0, speed_mps: 0.0}
params:
  ramp: {crest_x_m: 30.0, slope_rad: 0.2618, length_m: 40.0, waterline_distance_m: 12.0}
driver:
  - {t_s: 0.0, throttle: 0.4, brake: 0.0, steering: 0.0, mode: auto, gear: 1}
  - {t_s: 11.0, throttle: 0.0, brake: 0.2}
  - {t_s: 20.8, throttle: 0.3, brake: 0.0}
  - {t_s: 30.0, throttle: 1.0}
record:
  topics: [vehicle/state, vehicle/odom, imu/data]
