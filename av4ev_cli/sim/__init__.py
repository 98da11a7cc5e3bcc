"""The simulated kart: a kinematic bicycle over the one actuator plant (:mod:`av4ev_cli.plant`),
sensor models (GNSS, IMU, wheel speed in the MCS feedback, a rendered camera) and injected faults.
Deterministic for a seed. Frames: local ENU; the pose is the rear-axle centre.
"""
