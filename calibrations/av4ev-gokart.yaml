# AV4EV go-kart (University of Pennsylvania), see docs/files.md.
# Vehicle frame: x forward, y left, z up, origin at the centre of the rear axle.
name: av4ev-gokart
source: >-
  Geometry and mass from the AV4EV paper and its build documentation; top speed
  is the paper's pure-pursuit v_max; the 3 m/s^2 acceleration limits are the
  original race-line optimiser configuration (mlab-upenn gokart repositories).
wheelbase_m: 1.04
track_width_m: 0.95
width_m: 1.32        # overall width
length_m: 2.0
rear_overhang_m: 0.35       # footprint behind the rear axle (counts off-track events); ESTIMATED, not measured
mass_kg: 120.0
max_steer_shaft_deg: 55.0   # the main control unit clamps the command here
steering_ratio: 2.0         # shaft / road wheel; NOT measured yet (55 deg -> 27.5 deg)
max_speed_mps: 5.0
max_accel_mps2: 3.0
max_decel_mps2: 3.0
max_lat_accel_mps2: 3.0
# ggv:  # optional: limits by speed, linearly interpolated
#   - {v_mps: 0.0, ax_max_mps2: 3.0, ax_min_mps2: 3.0, ay_max_mps2: 3.0}
#   - {v_mps: 5.0, ax_max_mps2: 2.0, ax_min_mps2: 3.0, ay_max_mps2: 3.0}
actuators:   # shared by the simulator and the emulator (estimates, not measured)
  steer_rate_max_deg_s: 180.0   # steering-shaft slew rate
  steer_lag_s: 0.08             # steering-shaft first-order lag
  brake_build_up_s: 0.2         # brake-pressure time constant
  speed_lag_s: 0.5              # drivetrain speed time constant
gnss:        # main antenna lever arm from the rear-axle centre (see docs/files.md)
  antenna_x_m: 0.3
  antenna_y_m: 0.45             # ESTIMATED: main antenna on the left rear side (half the track width)
  antenna_z_m: 1.1
  # dual-antenna baseline (main -> aux) yaw vs vehicle x, CCW, degrees. The antennas sit on both
  # rear sides, so the baseline is lateral: main left, aux right -> -90. ESTIMATED from the build
  # photos; if the main antenna is on the right, use +90 and antenna_y_m: -0.45.
  heading_offset_deg: -90.0
camera:      # OAK-D mounting
  x_m: 0.2
  y_m: 0.0
  z_m: 1.25
  roll_deg: 0.0
  pitch_deg: 20.0               # tilted down
  yaw_deg: 0.0
