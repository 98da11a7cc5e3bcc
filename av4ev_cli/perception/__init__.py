"""Camera perception of the paper's reactive mode: grass mask, bird's-eye view (BEV), 361-ray scan.

Modules: :mod:`calibration` (the BEV calibration file and its geometry), :mod:`homography`
(fitting it from point pairs or a checkerboard), :mod:`grass` (the 0.6 g - b mask),
:mod:`scan` (the precomputed ray caster), :mod:`pipeline` (one frame, staged and timed),
:mod:`ground_projection` (the one pixel -> ground projection), :mod:`render` (synthetic track
frames with exact ground truth), :mod:`draw` (overlays, sheets), :mod:`tune` (choosing tau).
The work of ``calibrate-bev`` and ``tune-grass``: :mod:`bev_fit` and :mod:`tune_run` (they read
frames and write calibration files). numpy and cv2; nothing here knows the command line.
"""
