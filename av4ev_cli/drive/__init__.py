"""``av4ev drive``: localisation (ekf), control (pursuit, ftg), safety (watchdog, geofence), laps, the loop.

Each step is a plain function or a small object with one method; none knows the backend or the CLI.
Frames: local ENU (x east, y north), yaw counter-clockwise from east; vehicle x forward, y left.
"""
