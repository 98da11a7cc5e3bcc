# AV4EV drive config (av4ev drive --config FILE), see docs/drive.md. Every key is optional;
# these are the defaults. Units are in the key names; angles in radians.
max_speed_mps: null          # hard cap applied after every controller (null: the vehicle's max_speed_mps)
ekf:                         # localisation, state [x, y, yaw] at the rear-axle centre
  q_diag: [0.1, 0.1, 0.1]    # process noise per dt0_s step (m^2, m^2, rad^2); Q = diag * dt / dt0_s
  dt0_s: 0.02
  p0_diag: [1.0, 1.0, 0.1]   # covariance after (re)initialisation
  gnss_sigma_fixed_m: 0.02   # measurement sigma per axis by fix quality
  gnss_sigma_float_m: 0.2
  gnss_sigma_other_m: 1.5
  heading_sigma_rad: 0.02
  gate_position: 9.21        # Mahalanobis gate, chi^2 99 %, 2 dof
  gate_heading: 6.63         # 1 dof
  reset_after_rejects: 20    # this many rejected fixes in a row re-initialise the filter on the fix
pursuit:                     # adaptive pure pursuit
  rate_hz: 50.0
  lmin_m: 2.0                # L = lmin + (v / vmax)(lmax - lmin), clipped
  lmax_m: 5.0
  vmax_mps: 5.0
  kp: 2.0                    # shaft angle (rad) = kp * gamma + kd * d(gamma)/dt
  kd: 0.02                   # s; the paper's Kd = 1.0 applied per 50 Hz tick (docs/drive.md)
  dgamma_filter_s: 0.1       # low-pass time constant of d(gamma)/dt (0: raw difference)
  search_m: 30.0             # forward search window from the last index
ftg:                         # follow-the-gap on the 361-ray scan
  eps_m: 2.5                 # a ray is open when its range >= eps (unseen counts as blocked)
  vmin_mps: 2.0              # v = vmax - (|delta| / deltamax)(vmax - vmin), clipped
  vmax_mps: 5.0
  deltamax_rad: 1.0
  min_gap_rays: 1            # at most 361, the rays of a scan
safety:
  gnss_max_age_s: 0.5        # pursuit
  camera_max_age_s: 0.3      # reactive
  mcs_max_age_s: 0.5
  heading_max_age_s: 0.5     # the kart's IMU or dual-antenna heading (pursuit, --backend kart)
  missed_deadlines: 5        # in a row
  resume_after_s: 1.0        # of fresh data
  geofence_margin_m: 1.0     # localised position this far outside the edges stops the kart
  stop_repeats: 5            # stop commands sent on any exit
camera:                      # the camera on every backend (sim, kart, replay)
  rate_hz: 30.0              # frames per second; reactive ticks once a frame
  width_px: 640              # the frame size the simulator renders; the kart's when its capture does not say
  height_px: 360
log:                         # the MCAP log
  image_hz: 2.0              # CompressedImage rate in the log (every frame with --log-raw)
sim:                         # simulator sensor models (estimates)
  gnss_rate_hz: 10.0
  gnss_sigma_m: 0.02
  gnss_float_sigma_m: 0.15
  imu_rate_hz: 100.0
  imu_yaw_sigma_rad: 0.005
  imu_rate_sigma_radps: 0.01
  imu_rate_bias_radps: 0.002
  wheel_sigma_mps: 0.03
  mcs_rate_hz: 20.0
  camera_noise_sigma: 3.0
  camera_latency_s: 0.05     # capture-to-loop delay of the simulated frames (stamped at capture); < safety.camera_max_age_s
  start_offset_m: 1.0        # start on the race line this far past the start/finish line
# The kart's footprint behind the rear axle (rear_overhang_m) is in the vehicle file (docs/files.md).
