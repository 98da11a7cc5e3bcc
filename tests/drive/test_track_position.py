"""Where the kart is on the track: one look-up for the footprint, the EKF position and the progress, the
same figures as the footprint and the track frame give one by one."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from av4ev_cli.drive.geofence import TrackFrame, footprint
from av4ev_cli.drive.track_position import TrackPosition
from av4ev_cli.sim.kinematic_kart import KartState
from av4ev_cli.track import Track
from av4ev_cli.vehicle import load_vehicle

REPO = Path(__file__).resolve().parents[2]
VEH = load_vehicle(REPO / "calibrations" / "av4ev-gokart.yaml")


W_LEFT_M, W_RIGHT_M = 2.0, 3.0


def straight() -> Track:
    """Along +x: the left edge 2 m from the centre line (y = 2), the right 3 m (y = -3)."""
    x = np.arange(0.0, 100.0, 0.5)
    return Track("straight", np.column_stack([x, np.zeros_like(x)]), np.full(len(x), W_RIGHT_M),
                 np.full(len(x), W_LEFT_M), False)


def test_inside_the_edges():
    place = TrackPosition(TrackFrame(straight()), VEH)
    p = place(KartState(40.0, 0.0, 0.0), (40.0, 0.0))
    # facing along the track: the left corners are width/2 left of the centre line, nearest an edge
    assert p.footprint_outside_m == pytest.approx(VEH.width_m / 2 - W_LEFT_M)
    assert p.estimate_outside_m == pytest.approx(-W_LEFT_M) and p.progress_m == pytest.approx(40.0)


def test_a_corner_over_the_right_edge_and_the_estimate_beyond_the_left():
    place = TrackPosition(TrackFrame(straight()), VEH)
    p = place(KartState(50.0, -2.8, 0.0), (50.25, 3.5))
    assert p.footprint_outside_m == pytest.approx(2.8 + VEH.width_m / 2 - W_RIGHT_M)  # 0.46 m over the right edge
    assert p.estimate_outside_m == pytest.approx(3.5 - W_LEFT_M) and p.progress_m == pytest.approx(50.0)


@pytest.mark.parametrize("yaw_rad", [0.0, 0.7, -2.4, math.pi])
def test_the_same_figures_as_the_footprint_and_frame(yaw_rad):
    track = straight()
    frame = TrackFrame(track)
    judged, estimate = KartState(30.3, 0.9, yaw_rad), (31.1, -2.6)
    p = TrackPosition(frame, VEH)(judged, estimate)
    corners = footprint(judged.x_m, judged.y_m, yaw_rad, VEH.length_m, VEH.width_m, VEH.rear_overhang_m)
    assert p.footprint_outside_m == float(frame.outside_m(corners).max())  # to the last bit
    assert p.estimate_outside_m == float(frame.outside_m(np.array([estimate]))[0])
    i, _ = frame.locate(np.array([[judged.x_m, judged.y_m]]))
    assert p.progress_m == float(frame.s[int(i[0])])


def test_the_overhang_is_the_vehicle_files():
    track = straight()
    pose = KartState(20.0, 0.0, math.pi / 2)  # facing left, across the track: the front corners nearest the edge
    p = TrackPosition(TrackFrame(track), VEH)(pose, (20.0, 0.0))
    none = TrackPosition(TrackFrame(track), VEH.model_copy(update={"rear_overhang_m": 0.0}))(pose, (20.0, 0.0))
    assert p.footprint_outside_m == pytest.approx(VEH.length_m - VEH.rear_overhang_m - W_LEFT_M)
    assert none.footprint_outside_m == pytest.approx(VEH.length_m - W_LEFT_M)
