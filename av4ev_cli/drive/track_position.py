"""Stage 2b of a tick, where the kart is on the track: one look-up on the centre line for three things.

The *judged* pose is the one the run is scored by: the simulator's true pose, else the EKF's. Its footprint
(the vehicle file's ``length_m`` x ``width_m`` rectangle, ``rear_overhang_m`` behind the rear axle) gives
the off-track count; the EKF position gives the geofence; the judged pose's arc length gives the laps. The
six points go through :meth:`TrackFrame.locate` together. Local ENU metres; lateral offsets left positive.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from av4ev_cli.drive.geofence import TrackFrame
from av4ev_cli.drive.samples import GroundTruth
from av4ev_cli.vehicle import Vehicle


@dataclass(slots=True)
class Placement:
    """Distances beyond the nearer edge (m; <= 0 inside) and the judged pose's progress along the track (m)."""

    footprint_outside_m: float  # the footprint corner farthest out
    estimate_outside_m: float  # the EKF position
    progress_m: float  # arc length of the judged pose's nearest centre-line point


class TrackPosition:
    """The track frame and the footprint's corners in the vehicle frame (front left, front right, rear right,
    rear left: x forward, y left, from the rear-axle centre)."""

    def __init__(self, frame: TrackFrame, vehicle: Vehicle) -> None:
        self.frame = frame
        front_m, rear_m, half_m = vehicle.length_m - vehicle.rear_overhang_m, -vehicle.rear_overhang_m, vehicle.width_m / 2
        self.corners_m = ((front_m, half_m), (front_m, -half_m), (rear_m, -half_m), (rear_m, half_m))
        self._s_m = frame.s.tolist()

    def __call__(self, judged: GroundTruth, estimate_xy_m: tuple[float, float]) -> Placement:
        x_m, y_m = judged.x_m, judged.y_m
        c, s = math.cos(judged.yaw_rad), math.sin(judged.yaw_rad)
        points = [(x_m + c * ax - s * ay, y_m + s * ax + c * ay) for ax, ay in self.corners_m]
        points += [(float(estimate_xy_m[0]), float(estimate_xy_m[1])), (x_m, y_m)]
        placed = self.frame.place(points)
        return Placement(max(out for _, out in placed[:4]), placed[4][1], self._s_m[placed[5][0]])
