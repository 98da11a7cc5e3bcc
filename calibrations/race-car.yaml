# Generic race car for the TUM racetrack-database tests, see docs/files.md and docs/raceline.md.
# Vehicle frame: x forward, y left, z up, origin at the centre of the rear axle.
name: race-car
source: >-
  Test vehicle of issue 3 (2 m wide, 10 m/s^2 limits, 80 m/s) for race lines on the
  25 TUM racetrack-database tracks. Only width_m, max_speed_mps and the four
  acceleration limits are meant; wheelbase, track width, length, mass and the
  steering fields are PLACEHOLDERS (typical open-wheel race-car values), not a real car.
wheelbase_m: 3.0            # placeholder
track_width_m: 1.6          # placeholder
width_m: 2.0                # overall width
length_m: 4.7               # placeholder
mass_kg: 800.0              # placeholder
max_steer_shaft_deg: 40.0   # placeholder
steering_ratio: 2.0         # placeholder
max_speed_mps: 80.0
max_accel_mps2: 10.0
max_decel_mps2: 10.0
max_lat_accel_mps2: 10.0
