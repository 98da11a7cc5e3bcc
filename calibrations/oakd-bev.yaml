# AV4EV BEV calibration (docs/perception.md, docs/calibrate-bev.md). Camera: OAK-D colour, 1920x1080.
#
# homography: image pixel (u, v, 1) -> BEV pixel, at image_size; pixel centres at integer coordinates.
# BEV pixel of a ground point (x forward, y left, metres from the reference point):
#     u = u0 - y / resolution_m_per_px,   v = v0 - x / resolution_m_per_px,   (u0, v0) = vehicle_px
# so the BEV is 500 px = 20 m wide (10 m each side) and 700 px = 28 m deep, the kart at the bottom centre.
# The 2024 point pairs give no origin: it is taken to be the ground below the camera, which the
# vehicle file av4ev-gokart puts 0.2 m ahead of the rear-axle centre (reference_offset_m).
# The camera sees the ground from about 1.4 m ahead (the bottom image row); the horizon is near row 428.
# For a lower camera resolution (same 16:9 view) the homography and kernel sizes are scaled.
name: oakd-bev
source: >-
  AV4EV 2024 (UPenn, Purdue Grand Prix) BEV point pairs, 4 image<->ground pairs, raw pixels of the
  1920x1080 OAK-D colour camera; homography refitted here with cv2.getPerspectiveTransform. No lens
  model: the original OAK-D intrinsics (fx 1442.19, fy 1440.91, cx 943.94, cy 542.58) do not agree
  with these points as a flat-ground view from the vehicle file's camera pose, so none is used.
  tau and kernels tuned on frames rendered from the Purdue track textures (av4ev tune-grass), not yet
  on real camera frames.
kind: bev-calibration
image_size: [1920, 1080]       # width, height, px
bev_size: [500, 700]           # width, height, px
resolution_m_per_px: 0.04
vehicle_px: [250, 699]         # (u0, v0): BEV pixel of the reference point
reference_point: ground below the camera
reference_offset_m: [0.2, 0.0] # (x, y) of the reference point from the rear-axle centre, metres
homography:                    # image px -> BEV px (3x3, row by row)
  - [-0.0496688112186, -0.587337257407, 296.98772206]
  - [0.0, -1.61918683769, 738.737587339]
  - [0.0, -0.00233467177709, 1.0]
image_points:                  # (u, v) px, raw image
  - [58, 702]
  - [712, 493]
  - [1092, 493]
  - [1666, 702]
ground_points:                 # (x forward, y left) m from the reference point
  - [3.048, 2.6]
  - [12.192, 2.6]
  - [12.192, -2.4]
  - [3.048, -2.4]
rms_px: 0.0
rms_m: 0.0
max_range_m: 20.0              # rays longer than this are "free"
feature: paper                 # grass where 0.6 g - b >= tau (0-255 values, after the blur)
tau: 10.0
blur_px: 9                     # Gaussian kernel at image_size, px (odd); scaled with the resolution
open_px: 7                     # morphological open kernel, px (odd)
close_px: 15                   # morphological close kernel, px (odd)
camera_controls:               # lock these at the track after settle_s (docs/perception.md)
  auto_exposure: false
  exposure_us: null            # null: not measured yet; set with av4ev tune-grass --exposure-us
  iso: null
  auto_white_balance: false
  white_balance_k: null
  settle_s: 2.0
